// Atomic image writing through OpenImageIO, by svo::image (cli_write.h).
#include "cli_write.h"

#include "svo/image/image_io.h"

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <sys/stat.h>
#include <unistd.h>

namespace svo::cli {

std::string lowerExt(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  const std::size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string e = path.substr(dot);
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

std::string numberedName(const std::string& path, int frame) {
  const std::size_t slash = path.find_last_of('/');
  std::size_t dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) dot = path.size();
  char buf[16];
  std::snprintf(buf, sizeof buf, "_%04d", frame);
  return path.substr(0, dot) + buf + path.substr(dot);
}

namespace {
// ".NAME.tmp<tag>.EXT" beside `path` (the extension kept so that writers pick the same format).
std::string tempNameFor(const std::string& path, const std::string& tag) {
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "" : path.substr(0, slash + 1);
  const std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
  return dir + "." + base + ".tmp" + tag + lowerExt(path);
}

bool isDirectory(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

// Writes the image for destination `dest` into `file` (the writer is chosen by dest's
// extension); on failure removes `file` and sets "<dest>: <reason>".
bool writeImageFile(const std::string& dest, const std::string& file, int w, int h, int channels, PixelType pixelType,
                    const void* data, const std::vector<std::string>& names, std::string* err) {
  const image::PixelType type = pixelType == PixelType::UInt8    ? image::PixelType::UInt8
                                : pixelType == PixelType::UInt16 ? image::PixelType::UInt16
                                                                 : image::PixelType::Float;
  if (isDirectory(dest)) {
    *err = dest + ": output path is a directory";
    return false;
  }
  std::string e;
  switch (image::write(dest, file, w, h, channels, type, data, names, &e)) {
    case image::WriteResult::Ok:
      return true;
    case image::WriteResult::NoWriter:
      *err = dest + ": no image writer for this file type (" + e + ")";
      return false;
    case image::WriteResult::Unavailable:
      *err = dest + ": " + e;
      return false;
    case image::WriteResult::Failed:
      break;
  }
  *err = dest + ": cannot write (" + e + ")";
  std::remove(file.c_str());
  return false;
}
}  // namespace

bool writeImageAtomic(const std::string& path, int w, int h, int channels, PixelType pixelType,
                      const void* data, const std::vector<std::string>& names, std::string* err) {
  const std::string tmp = tempNameFor(path, std::to_string(::getpid()));
  if (!writeImageFile(path, tmp, w, h, channels, pixelType, data, names, err)) return false;
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    *err = path + ": cannot rename the temporary file into place (" + std::strerror(errno) + ")";
    std::remove(tmp.c_str());
    return false;
  }
  return true;
}

StagedOutputs::~StagedOutputs() {
  if (committed_) return;
  for (const auto& f : files_) std::remove(f.first.c_str());
}

std::string StagedOutputs::stage(const std::string& path) {
  const std::string tmp =
      tempNameFor(path, "-stage-" + std::to_string(::getpid()) + "-" + std::to_string(files_.size()));
  files_.emplace_back(tmp, path);
  return tmp;
}

bool StagedOutputs::writeImage(const std::string& path, int w, int h, int channels, PixelType type,
                               const void* data, const std::vector<std::string>& names, std::string* err) {
  return writeImageFile(path, stage(path), w, h, channels, type, data, names, err);
}

bool StagedOutputs::writeFile(const std::string& path, const void* data, std::size_t size, std::string* err) {
  if (isDirectory(path)) {
    *err = path + ": output path is a directory";
    return false;
  }
  const std::string tmp = stage(path);
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (!f) {
    *err = path + ": cannot write (" + std::strerror(errno) + ")";
    return false;
  }
  const bool ok = (size == 0 || std::fwrite(data, 1, size, f) == size) && std::fflush(f) == 0 && ::fsync(fileno(f)) == 0;
  const int e = errno;
  if (std::fclose(f) != 0 || !ok) {
    *err = path + ": cannot write (" + std::strerror(ok ? errno : e) + ")";
    std::remove(tmp.c_str());
    return false;
  }
  return true;
}

bool StagedOutputs::commit(std::string* err) {
  for (const auto& f : files_) {
    if (isDirectory(f.second)) {
      *err = f.second + ": output path is a directory";
      return false;  // the destructor removes every temporary
    }
  }
  for (std::size_t i = 0; i < files_.size(); ++i) {
    if (std::rename(files_[i].first.c_str(), files_[i].second.c_str()) != 0) {
      *err = files_[i].second + ": cannot rename the temporary file into place (" + std::strerror(errno) + ")";
      for (std::size_t j = i; j < files_.size(); ++j) std::remove(files_[j].first.c_str());
      committed_ = true;
      return false;
    }
  }
  committed_ = true;
  return true;
}

}  // namespace svo::cli
