// cli/common/cli_image.h
// Brief: reading images (PNG, or any format OpenImageIO reads) into runtime::Frame for the CLIs
// that compare images, with the coverage mask taken from the alpha channel or a background
// colour, and frame-sequence file patterns.
#pragma once

#include "svo/runtime/renderer.h"

#include <cstdint>
#include <string>

namespace svo::cli {

struct ImageRead {
  // How Frame::coverage is derived: an image with an alpha channel is covered where alpha > 0;
  // otherwise where its RGB differs from `background` (svo-render writes RGB with its
  // --background colour, default 0,0,0, on every uncovered pixel).
  std::uint8_t background[3] = {0, 0, 0};
  bool use_alpha = true;  // false: ignore alpha, always compare against `background`
};

// Reads `path` into *frame: colour as 8-bit RGB (one grey channel is replicated; 16-bit and float
// images are converted by OpenImageIO), coverage as ImageRead says, no depth or ids. Returns an
// empty string or "<path>: <reason>"; *isIoError tells a file that cannot be opened (exit 2)
// from one that is not a readable image (exit 3).
std::string readImage(const std::string& path, const ImageRead& how, runtime::Frame* frame, bool* isIoError);

// True when `pattern` holds one printf integer conversion (%d, %04d, ...) and nothing else
// with a '%' except "%%"; frameName(pattern, k) then expands it.
bool isFramePattern(const std::string& pattern);
std::string frameName(const std::string& pattern, int k);

}  // namespace svo::cli
