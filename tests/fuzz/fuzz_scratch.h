// Shared by the import fuzz targets: importScene() takes a path, so each input is written to a
// file in a per-process scratch directory and imported from there.
//
// Multi-file inputs. An input may carry companion files (a glTF's external .bin buffer or
// texture, an OBJ's .mtl). After the main file, each companion starts with a line
//   \n--svo-fuzz-file NAME\n
// and runs to the next such line or the end. NAME must be a plain file name (see plainName);
// companions with other names are dropped. Every file lives in the scratch directory, which is
// emptied before each input, so an import sees only what the input itself contains.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

namespace svo::fuzz {

inline constexpr std::string_view kPartSeparator = "\n--svo-fuzz-file ";

// True for 1..64 characters of [A-Za-z0-9_.-], not starting with '.', without "..": a name that
// resolves inside the directory it is joined to.
inline bool plainName(std::string_view s) {
  if (s.empty() || s.size() > 64 || s[0] == '.' || s.find("..") != std::string_view::npos) return false;
  for (char c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
                    c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

struct Part {
  std::string name;  // empty for the main file
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;
};

// Splits an input into the main file and its companions (format above).
inline std::vector<Part> splitParts(const std::uint8_t* data, std::size_t size) {
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  std::vector<Part> parts;
  std::size_t begin = 0;
  std::string name;
  for (;;) {
    const std::size_t sep = all.find(kPartSeparator, begin);
    const std::size_t end = sep == std::string_view::npos ? size : sep;
    parts.push_back(Part{name, data + begin, end - begin});
    if (sep == std::string_view::npos) break;
    const std::size_t nameBegin = sep + kPartSeparator.size();
    const std::size_t eol = all.find('\n', nameBegin);
    if (eol == std::string_view::npos) break;  // a separator without a name line ends the input
    name = std::string(all.substr(nameBegin, eol - nameBegin));
    begin = eol + 1;
  }
  return parts;
}

// A directory of this process under $TMPDIR (or /dev/shm, else /tmp), removed at exit.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& tag) {
    const char* tmp = std::getenv("TMPDIR");
    std::filesystem::path base = tmp && *tmp ? tmp : (std::filesystem::is_directory("/dev/shm") ? "/dev/shm" : "/tmp");
    dir_ = base / ("svo-fuzz-" + tag + "-" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;

  // Removes every file of the previous input.
  void clear() {
    for (const auto& e : std::filesystem::directory_iterator(dir_)) std::filesystem::remove_all(e.path());
  }
  // Writes `name` (a plain name) and returns its path.
  std::string write(const std::string& name, const std::uint8_t* data, std::size_t size) {
    const std::string path = (dir_ / name).string();
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
    if (!f) std::abort();  // the harness itself failed: not a finding about the input
    return path;
  }
  // Writes the main part as `mainName` and the companions with plain names.
  std::string writeParts(const std::vector<Part>& parts, const std::string& mainName) {
    clear();
    for (std::size_t i = 1; i < parts.size(); ++i)
      if (plainName(parts[i].name) && parts[i].name != mainName) write(parts[i].name, parts[i].data, parts[i].size);
    return write(mainName, parts[0].data, parts[0].size);
  }

 private:
  std::filesystem::path dir_;
};

}  // namespace svo::fuzz
