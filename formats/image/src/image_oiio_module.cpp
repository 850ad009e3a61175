// image_oiio_module.cpp: libsvo_image_oiio.so, OpenImageIO behind the C interface of
// image_module_abi.h (see svo/image/image_io.h for why it is a module).
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>

#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "image_module_abi.h"

namespace {

void setError(const std::string& s, char* err, size_t size) {
  if (!err || size == 0) return;
  const size_t n = s.size() < size - 1 ? s.size() : size - 1;
  std::memcpy(err, s.data(), n);
  err[n] = '\0';
}

struct Handle {
  std::unique_ptr<OIIO::Filesystem::IOMemReader> reader;  // memory input: outlives `in`
  std::unique_ptr<OIIO::ImageInput> in;
};

void fillSpec(const OIIO::ImageSpec& s, svo_image_spec* spec) {
  spec->width = s.width;
  spec->height = s.height;
  spec->depth = s.depth;
  spec->channels = s.nchannels;
}

// Runs `open` on a new handle; the handle with *spec filled, or null with OpenImageIO's error
// (or the exception's) in err.
template <typename Open>
void* openWith(Open open, svo_image_spec* spec, char* err, size_t err_size) {
  try {
    auto h = std::make_unique<Handle>();
    open(*h);
    if (!h->in) {
      setError(OIIO::geterror(), err, err_size);
      return nullptr;
    }
    fillSpec(h->in->spec(), spec);
    return h.release();
  } catch (const std::exception& e) {
    setError(e.what(), err, err_size);
  } catch (...) {
    setError("unknown OpenImageIO failure", err, err_size);
  }
  return nullptr;
}

}  // namespace

extern "C" {

__attribute__((visibility("default"))) int svo_image_abi(void) { return SVO_IMAGE_MODULE_ABI; }

__attribute__((visibility("default"))) void* svo_image_open_file(const char* path, svo_image_spec* spec, char* err,
                                                                 size_t err_size) {
  return openWith([&](Handle& h) { h.in = OIIO::ImageInput::open(path); }, spec, err, err_size);
}

__attribute__((visibility("default"))) void* svo_image_open_memory(const unsigned char* data, size_t size,
                                                                   const char* name, svo_image_spec* spec, char* err,
                                                                   size_t err_size) {
  return openWith(
      [&](Handle& h) {
        h.reader = std::make_unique<OIIO::Filesystem::IOMemReader>(const_cast<unsigned char*>(data), size);
        h.in = OIIO::ImageInput::open(name, nullptr, h.reader.get());
      },
      spec, err, err_size);
}

__attribute__((visibility("default"))) int svo_image_read_u8(void* handle, int channels, unsigned char* out,
                                                             char* err, size_t err_size) {
  try {
    auto* h = static_cast<Handle*>(handle);
    if (h->in->read_image(0, 0, 0, channels, OIIO::TypeDesc::UINT8, out)) return 1;
    setError(h->in->geterror(), err, err_size);
  } catch (const std::exception& e) {
    setError(e.what(), err, err_size);
  } catch (...) {
    setError("unknown OpenImageIO failure", err, err_size);
  }
  return 0;
}

__attribute__((visibility("default"))) void svo_image_close(void* handle) {
  auto* h = static_cast<Handle*>(handle);
  if (!h) return;
  try {
    h->in->close();
  } catch (...) {
  }
  delete h;
}

__attribute__((visibility("default"))) int svo_image_write(const char* dest, const char* file, int width, int height,
                                                           int channels, int type, const void* data,
                                                           const char* const* names, int name_count, char* err,
                                                           size_t err_size) {
  try {
    const OIIO::TypeDesc t = type == 0 ? OIIO::TypeDesc::UINT8 : type == 1 ? OIIO::TypeDesc::UINT16 : OIIO::TypeDesc::FLOAT;
    auto out = OIIO::ImageOutput::create(dest);
    if (!out) {
      setError(OIIO::geterror(), err, err_size);
      return 1;
    }
    OIIO::ImageSpec spec(width, height, channels, t);
    if (name_count > 0) {
      spec.channelnames.clear();
      for (int i = 0; i < name_count; ++i) spec.channelnames.emplace_back(names[i]);
    }
    if (!out->open(file, spec)) {
      setError(out->geterror(), err, err_size);
      return 2;
    }
    if (!(out->write_image(t, data) && out->close())) {
      setError(out->geterror(), err, err_size);
      return 2;
    }
    return 0;
  } catch (const std::exception& e) {
    setError(e.what(), err, err_size);
  } catch (...) {
    setError("unknown OpenImageIO failure", err, err_size);
  }
  return 2;
}

}  // extern "C"
