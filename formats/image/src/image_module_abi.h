// image_module_abi.h: the C interface between svo_image (image_io.cpp, the loader) and the
// module libsvo_image_oiio.so (image_oiio_module.cpp, the only code that links OpenImageIO).
// Plain C types only, so that nothing of either side's C++ runtime crosses the boundary; the
// module catches every exception. Errors are copied, truncated, into the caller's buffer.
#pragma once

#include <stddef.h>

extern "C" {

#define SVO_IMAGE_MODULE_ABI 1

typedef struct svo_image_spec {
  int width, height, depth, channels;
} svo_image_spec;

// Returns SVO_IMAGE_MODULE_ABI (the loader refuses a module of another version).
typedef int (*svo_image_abi_fn)(void);
// Opens a file / a memory buffer (decoder chosen by name's extension); fills *spec. Returns an
// opaque handle, or null with err set.
typedef void* (*svo_image_open_file_fn)(const char* path, svo_image_spec* spec, char* err, size_t err_size);
typedef void* (*svo_image_open_memory_fn)(const unsigned char* data, size_t size, const char* name,
                                          svo_image_spec* spec, char* err, size_t err_size);
// Reads the first subimage as `channels` UINT8 channels. Returns 1, or 0 with err set.
typedef int (*svo_image_read_u8_fn)(void* handle, int channels, unsigned char* out, char* err, size_t err_size);
typedef void (*svo_image_close_fn)(void* handle);
// Writes `file` with dest's writer. type: 0 UINT8, 1 UINT16, 2 FLOAT. Returns 0 (ok), 1 (no
// writer for dest's extension), 2 (write failed).
typedef int (*svo_image_write_fn)(const char* dest, const char* file, int width, int height, int channels, int type,
                                  const void* data, const char* const* names, int name_count, char* err,
                                  size_t err_size);
}
