// Image reading for the comparing CLIs (OpenImageIO through svo::image), and frame-sequence
// patterns.
#include "cli_image.h"

#include "svo/image/image_io.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <vector>

namespace svo::cli {

std::string readImage(const std::string& path, const ImageRead& how, runtime::Frame* frame, bool* isIoError) {
  *isIoError = false;
  if (std::FILE* f = std::fopen(path.c_str(), "rb")) {
    std::fclose(f);
  } else {
    *isIoError = true;
    return path + ": cannot open (" + std::strerror(errno) + ")";
  }
  std::string e;
  auto in = image::Input::openFile(path, &e);
  if (!in) return path + ": not a readable image (" + e + ")";
  const image::Spec& spec = in->spec();
  const int channels = spec.channels;
  if (spec.width <= 0 || spec.height <= 0 || spec.depth > 1) return path + ": not a 2-D image";
  if (channels != 1 && channels != 2 && channels != 3 && channels != 4)
    return path + ": " + std::to_string(channels) + " channels (expected grey, grey+alpha, RGB or RGBA)";
  const std::size_t W = static_cast<std::size_t>(spec.width), H = static_cast<std::size_t>(spec.height);
  std::vector<std::uint8_t> px(W * H * static_cast<std::size_t>(channels));
  if (!in->readUInt8(channels, px.data(), &e)) return path + ": cannot decode (" + e + ")";
  in.reset();
  const int alpha = (channels == 2 || channels == 4) ? channels - 1 : -1;
  frame->width = static_cast<std::uint32_t>(W);
  frame->height = static_cast<std::uint32_t>(H);
  frame->color.assign(3 * W * H, 0);
  frame->coverage.assign(W * H, 0);
  frame->depth.clear();
  frame->ids.clear();
  frame->stats = runtime::FrameStats{};
  const std::size_t nc = static_cast<std::size_t>(channels);
  for (std::size_t p = 0; p < W * H; ++p) {
    const std::uint8_t* s = px.data() + nc * p;
    std::uint8_t* d = frame->color.data() + 3 * p;
    for (std::size_t c = 0; c < 3; ++c) d[c] = channels >= 3 ? s[c] : s[0];
    bool covered;
    if (alpha >= 0 && how.use_alpha) covered = s[alpha] > 0;
    else covered = d[0] != how.background[0] || d[1] != how.background[1] || d[2] != how.background[2];
    frame->coverage[p] = covered ? 1 : 0;
  }
  return {};
}

bool isFramePattern(const std::string& pattern) {
  int conversions = 0;
  for (std::size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') continue;
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      ++i;
      continue;
    }
    std::size_t j = i + 1;
    if (j < pattern.size() && pattern[j] == '0') ++j;
    while (j < pattern.size() && pattern[j] >= '0' && pattern[j] <= '9') ++j;
    if (j >= pattern.size() || pattern[j] != 'd' || j - i > 4) return false;
    ++conversions;
    i = j;
  }
  return conversions == 1;
}

std::string frameName(const std::string& pattern, int k) {
  std::vector<char> buf(pattern.size() + 32);
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
  std::snprintf(buf.data(), buf.size(), pattern.c_str(), k);  // checked by isFramePattern
#pragma GCC diagnostic pop
  return buf.data();
}

}  // namespace svo::cli
