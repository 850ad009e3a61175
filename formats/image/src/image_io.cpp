// image_io.cpp: svo::image, OpenImageIO through the module libsvo_image_oiio.so, loaded on first
// use (svo/image/image_io.h says why and where it is looked for).
#include "svo/image/image_io.h"

#include <dlfcn.h>
#include <unistd.h>

#include <climits>
#include <cstdlib>
#include <mutex>

#include "image_module_abi.h"

namespace svo::image {
namespace {

constexpr std::size_t kErrSize = 1024;

struct Module {
  svo_image_open_file_fn open_file = nullptr;
  svo_image_open_memory_fn open_memory = nullptr;
  svo_image_read_u8_fn read_u8 = nullptr;
  svo_image_close_fn close = nullptr;
  svo_image_write_fn write = nullptr;
  std::string error;  // empty: loaded
};

std::string programDirectory() {
  char buf[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return {};
  std::string p(buf, static_cast<std::size_t>(n));
  const auto slash = p.rfind('/');
  return slash == std::string::npos ? std::string() : p.substr(0, slash);
}

template <typename F>
bool symbol(void* lib, const char* name, F* out) {
  *out = reinterpret_cast<F>(::dlsym(lib, name));
  return *out != nullptr;
}

// Loads the first candidate that opens and has every entry point of this ABI version; the
// module stays loaded for the life of the process.
Module load() {
  std::vector<std::string> candidates;
  if (const char* env = std::getenv("SVO_IMAGE_MODULE"); env && *env) candidates.emplace_back(env);
  const std::string dir = programDirectory();
  if (!dir.empty()) candidates.push_back(dir + "/" SVO_IMAGE_MODULE_FROM_BINDIR);
  // The build tree's module only for the build tree's programs: an installed or copied program
  // never picks up a module of some build that happens to exist.
  const std::string build = SVO_IMAGE_BUILD_DIR "/";
  if (dir.compare(0, build.size(), build) == 0) candidates.emplace_back(SVO_IMAGE_MODULE_BUILD);
  candidates.emplace_back(SVO_IMAGE_MODULE_INSTALLED);
  Module m;
  std::string tried;
  for (const std::string& path : candidates) {
    if (::access(path.c_str(), F_OK) != 0) {
      tried += (tried.empty() ? "" : "; ") + path + " (missing)";
      continue;
    }
    void* lib = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
      const char* e = ::dlerror();
      tried += (tried.empty() ? "" : "; ") + path + " (" + (e ? e : "dlopen failed") + ")";
      continue;
    }
    svo_image_abi_fn abi = nullptr;
    if (!symbol(lib, "svo_image_abi", &abi) || abi() != SVO_IMAGE_MODULE_ABI ||
        !symbol(lib, "svo_image_open_file", &m.open_file) || !symbol(lib, "svo_image_open_memory", &m.open_memory) ||
        !symbol(lib, "svo_image_read_u8", &m.read_u8) || !symbol(lib, "svo_image_close", &m.close) ||
        !symbol(lib, "svo_image_write", &m.write)) {
      tried += (tried.empty() ? "" : "; ") + path + " (not an svo image module of interface version " +
               std::to_string(SVO_IMAGE_MODULE_ABI) + ")";
      ::dlclose(lib);
      m = Module{};
      continue;
    }
    return m;
  }
  m.error = "image support (OpenImageIO) is not available: libsvo_image_oiio.so not loaded (set SVO_IMAGE_MODULE "
            "to its path); tried " + tried;
  return m;
}

const Module& module() {
  static std::once_flag once;
  static Module m;
  std::call_once(once, [] { m = load(); });
  return m;
}

std::string text(const char* err) { return std::string(err); }

}  // namespace

std::string moduleError() { return module().error; }

Input::~Input() {
  if (handle_) module().close(handle_);
}

std::unique_ptr<Input> Input::openFile(const std::string& path, std::string* err) {
  const Module& m = module();
  if (!m.error.empty()) {
    *err = m.error;
    return nullptr;
  }
  char e[kErrSize] = {0};
  svo_image_spec s{};
  void* h = m.open_file(path.c_str(), &s, e, sizeof e);
  if (!h) {
    *err = text(e);
    return nullptr;
  }
  std::unique_ptr<Input> in(new Input());
  in->handle_ = h;
  in->spec_ = Spec{s.width, s.height, s.depth, s.channels};
  return in;
}

std::unique_ptr<Input> Input::openMemory(const std::uint8_t* data, std::size_t size, const std::string& name,
                                         std::string* err) {
  const Module& m = module();
  if (!m.error.empty()) {
    *err = m.error;
    return nullptr;
  }
  char e[kErrSize] = {0};
  svo_image_spec s{};
  void* h = m.open_memory(data, size, name.c_str(), &s, e, sizeof e);
  if (!h) {
    *err = text(e);
    return nullptr;
  }
  std::unique_ptr<Input> in(new Input());
  in->handle_ = h;
  in->spec_ = Spec{s.width, s.height, s.depth, s.channels};
  return in;
}

bool Input::readUInt8(int channels, std::uint8_t* out, std::string* err) {
  char e[kErrSize] = {0};
  if (module().read_u8(handle_, channels, out, e, sizeof e)) return true;
  *err = text(e);
  return false;
}

WriteResult write(const std::string& dest, const std::string& file, int width, int height, int channels,
                  PixelType type, const void* data, const std::vector<std::string>& names, std::string* err) {
  const Module& m = module();
  if (!m.error.empty()) {
    *err = m.error;
    return WriteResult::Unavailable;
  }
  std::vector<const char*> n;
  n.reserve(names.size());
  for (const std::string& s : names) n.push_back(s.c_str());
  char e[kErrSize] = {0};
  const int r = m.write(dest.c_str(), file.c_str(), width, height, channels, static_cast<int>(type), data, n.data(),
                        static_cast<int>(n.size()), e, sizeof e);
  *err = text(e);
  return r == 0 ? WriteResult::Ok : r == 1 ? WriteResult::NoWriter : WriteResult::Failed;
}

}  // namespace svo::image
