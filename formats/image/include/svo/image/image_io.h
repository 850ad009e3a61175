// svo/image/image_io.h
// Brief: reading and writing raster images (PNG, JPEG, EXR, ... whatever OpenImageIO handles)
// for the importers and the command-line tools, through OpenImageIO loaded on first use.
//
// Why a loaded module: Debian's OpenImageIO links about 250 shared libraries (OpenCV, FFmpeg,
// GDAL, GStreamer, ...). Linked into a program, they cost every start of it about 0.4 s of CPU
// (measured on the 2-core development VM: an empty main() linked with OpenImageIO against one
// without), although most runs of svo-bake or svo-render never touch an image. So OpenImageIO is
// linked only into the module libsvo_image_oiio.so, which the first call here loads
// (dlopen). It is looked for, in this order:
//   1. $SVO_IMAGE_MODULE (a path to the module), when set;
//   2. next to the running program, at the installed layout's relative path
//      (bin/../lib/svo/libsvo_image_oiio.so, with the configured library directory);
//   3. the build tree's module, for programs inside the build tree (the tools and tests of a
//      build; an installed or copied program never loads a build tree's module);
//   4. the configured install prefix's library directory.
// When none loads, every call fails with a message that names the paths tried and dlerror's
// reason. Thread-safe: the module is loaded once; the calls are as thread-safe as OpenImageIO.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace svo::image {

struct Spec {
  int width = 0, height = 0, depth = 0, channels = 0;
};

// An open image to decode. open*() return nullptr with *err set ("cannot ..." with OpenImageIO's
// reason; or the module's load failure).
class Input {
 public:
  ~Input();
  Input(const Input&) = delete;
  Input& operator=(const Input&) = delete;
  // `path` is read by OpenImageIO (the format from the content or the extension).
  static std::unique_ptr<Input> openFile(const std::string& path, std::string* err);
  // `data` (kept alive by the caller until the Input is gone) decoded as the format that the
  // extension of `name` selects.
  static std::unique_ptr<Input> openMemory(const std::uint8_t* data, std::size_t size, const std::string& name,
                                           std::string* err);
  const Spec& spec() const { return spec_; }
  // Decodes the first subimage into `channels` 8-bit channels per pixel (row-major, top row
  // first; converted from 16-bit or float by OpenImageIO). `out` holds width*height*channels
  // bytes. False with *err set (OpenImageIO's reason, possibly empty).
  bool readUInt8(int channels, std::uint8_t* out, std::string* err);

 private:
  Input() = default;
  void* handle_ = nullptr;
  Spec spec_;
};

enum class PixelType { UInt8 = 0, UInt16 = 1, Float = 2 };

enum class WriteResult { Ok = 0, NoWriter = 1, Failed = 2, Unavailable = 3 };

// Writes `file` with the writer that the extension of `dest` selects (so that a temporary name
// can be written for a destination), `channels` interleaved channels of `type`, row-major, top
// row first; `names` are channel names (empty: the writer's defaults). NoWriter: no writer for
// the extension; Failed: the write failed (`file` may be left behind for the caller to remove);
// Unavailable: the module did not load (nothing written). *err is the reason.
WriteResult write(const std::string& dest, const std::string& file, int width, int height, int channels,
                  PixelType type, const void* data, const std::vector<std::string>& names, std::string* err);

// Empty when the module is loaded (loading it now if needed), else the reason.
std::string moduleError();

}  // namespace svo::image
