// Atomic image writing through OpenImageIO (cli_write.h).
#include "cli_write.h"

#include <OpenImageIO/imageio.h>

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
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

namespace {
std::string tempNameFor(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  const std::string dir = slash == std::string::npos ? "" : path.substr(0, slash + 1);
  const std::string base = slash == std::string::npos ? path : path.substr(slash + 1);
  return dir + "." + base + ".tmp" + std::to_string(::getpid()) + lowerExt(path);
}
}  // namespace

bool writeImageAtomic(const std::string& path, int w, int h, int channels, PixelType pixelType,
                      const void* data, const std::vector<std::string>& names, std::string* err) {
  const OIIO::TypeDesc type = pixelType == PixelType::UInt8    ? OIIO::TypeDesc::UINT8
                              : pixelType == PixelType::UInt16 ? OIIO::TypeDesc::UINT16
                                                               : OIIO::TypeDesc::FLOAT;
  auto out = OIIO::ImageOutput::create(path);
  if (!out) {
    *err = path + ": no image writer for this file type (" + OIIO::geterror() + ")";
    return false;
  }
  OIIO::ImageSpec spec(w, h, channels, type);
  if (!names.empty()) spec.channelnames = names;
  const std::string tmp = tempNameFor(path);
  if (!out->open(tmp, spec)) {
    *err = path + ": cannot write (" + out->geterror() + ")";
    return false;
  }
  const bool ok = out->write_image(type, data) && out->close();
  if (!ok) {
    *err = path + ": cannot write (" + out->geterror() + ")";
    std::remove(tmp.c_str());
    return false;
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    *err = path + ": cannot rename the temporary file into place (" + std::strerror(errno) + ")";
    std::remove(tmp.c_str());
    return false;
  }
  return true;
}

}  // namespace svo::cli
