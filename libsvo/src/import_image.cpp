// import_image.cpp: texture decoding for the importers with OpenImageIO, through svo::image (from
// memory for glTF data URIs and GLB buffer views, from a file for external images), always to
// RGBA8.

#include <cstring>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "import_internal.h"
#include "svo/bake/import.h"
#include "svo/image/image_io.h"

namespace svo::bake::detail {
namespace {

// A file name whose extension selects OpenImageIO's decoder, from the leading bytes (which win)
// or the hint.
std::string decoderName(const std::uint8_t* d, std::size_t n, const std::string& hint) {
  if (n >= 8 && std::memcmp(d, "\x89PNG\r\n\x1a\n", 8) == 0) return "image.png";
  if (n >= 3 && d[0] == 0xFF && d[1] == 0xD8 && d[2] == 0xFF) return "image.jpg";
  if (n >= 12 && std::memcmp(d, "RIFF", 4) == 0 && std::memcmp(d + 8, "WEBP", 4) == 0)
    return "image.webp";
  if (n >= 2 && d[0] == 'B' && d[1] == 'M') return "image.bmp";
  if (n >= 6 && (std::memcmp(d, "GIF87a", 6) == 0 || std::memcmp(d, "GIF89a", 6) == 0))
    return "image.gif";
  if (n >= 4 && (std::memcmp(d, "II*\0", 4) == 0 || std::memcmp(d, "MM\0*", 4) == 0))
    return "image.tif";
  return hint;
}

// A PNG whose chunks (length, type, data, CRC) do not all lie inside the data before IEND is
// refused before OpenImageIO sees it: when libpng reads past the end, OpenImageIO's read
// callback longjmps out of C++ code (png_error) and leaks its error string, so under a leak
// checker a truncated texture would count as a leak (found by fuzz_import_gltf). Empty when the
// data is not a PNG or is complete.
std::string truncatedPng(const std::uint8_t* d, std::size_t n) {
  if (n < 8 || std::memcmp(d, "\x89PNG\r\n\x1a\n", 8) != 0) return {};
  std::size_t at = 8;
  for (;;) {
    if (n - at < 12) return "PNG data truncated: chunk at byte " + std::to_string(at) + " has no complete header";
    const std::uint32_t len = (std::uint32_t{d[at]} << 24) | (std::uint32_t{d[at + 1]} << 16) |
                              (std::uint32_t{d[at + 2]} << 8) | std::uint32_t{d[at + 3]};
    if (len > n - at - 12)
      return "PNG data truncated: chunk at byte " + std::to_string(at) + " runs past the end";
    if (std::memcmp(d + at + 4, "IEND", 4) == 0) return {};
    at += 12 + std::size_t{len};
  }
}

ImageResult decode(image::Input* in, Texture* out) {
  const image::Spec& spec = in->spec();
  if (spec.width <= 0 || spec.height <= 0 || spec.channels <= 0) return {"image has no pixels"};
  if (spec.width > kImportMaxTextureSize || spec.height > kImportMaxTextureSize) {
    return {"image is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) +
                ", larger than the limit of " + std::to_string(kImportMaxTextureSize),
            true};
  }
  if (spec.depth > 1) return {"volume images are not supported"};
  const int nc = spec.channels;
  const std::size_t pixels = static_cast<std::size_t>(spec.width) * static_cast<std::size_t>(spec.height);
  std::vector<std::uint8_t> raw(pixels * static_cast<std::size_t>(nc));
  if (std::string e; !in->readUInt8(nc, raw.data(), &e)) {
    return {"decoding failed" + (e.empty() ? std::string() : ": " + e)};
  }
  out->width = spec.width;
  out->height = spec.height;
  out->rgba.assign(pixels * 4, 255);
  for (std::size_t i = 0; i < pixels; ++i) {
    const std::uint8_t* s = &raw[i * static_cast<std::size_t>(nc)];
    std::uint8_t* o = &out->rgba[i * 4];
    if (nc == 1) {
      o[0] = o[1] = o[2] = s[0];
    } else if (nc == 2) {
      o[0] = o[1] = o[2] = s[0];
      o[3] = s[1];
    } else {
      o[0] = s[0];
      o[1] = s[1];
      o[2] = s[2];
      if (nc >= 4) o[3] = s[3];
    }
  }
  return {};
}

}  // namespace

ImageResult decodeImageMemory(const std::uint8_t* data, std::size_t size, const std::string& name_hint,
                              Texture* out) {
  if (size == 0) return {"image data is empty"};
  if (std::string t = truncatedPng(data, size); !t.empty()) return {t};
  const std::string name = decoderName(data, size, name_hint);
  std::string e;
  auto in = image::Input::openMemory(data, size, name, &e);
  if (!in) return {"cannot decode the image data" + (e.empty() ? std::string() : " (" + e + ")")};
  return decode(in.get(), out);
}

ImageResult decodeImageFile(const std::string& path, Texture* out) {
  {
    std::ifstream f(path, std::ios::binary);
    if (!f) return {"cannot open '" + path + "'"};
    const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    if (std::string t = truncatedPng(bytes.data(), bytes.size()); !t.empty()) return {"'" + path + "': " + t};
  }
  std::string e;
  auto in = image::Input::openFile(path, &e);
  if (!in) return {"cannot decode '" + path + "'" + (e.empty() ? std::string() : " (" + e + ")")};
  return decode(in.get(), out);
}

}  // namespace svo::bake::detail
