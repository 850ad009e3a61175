// Supersampling through any backend: one k-times larger render, box-filtered (supersample.h).
#include "svo/runtime/supersample.h"

#include "svo/runtime/shading.h"
#include "svo/runtime/tiles.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>

namespace svo::runtime {

namespace {

// sRGB8 value -> linear light, through the shader's own decode table.
const std::array<double, 256>& decode8() {
  static const std::array<double, 256> t = [] {
    std::array<double, 256> a{};
    for (int i = 0; i < 256; ++i) a[static_cast<std::size_t>(i)] = srgbToLinearTable(static_cast<float>(i) / 255.0f);
    return a;
  }();
  return t;
}

std::string sizeText(std::uint64_t w, std::uint64_t h) { return std::to_string(w) + "x" + std::to_string(h); }

}  // namespace

Error validateSupersample(const Camera& camera, unsigned k) {
  if (k < 1 || k > kMaxSupersample)
    return Error::make(ErrorCode::InvalidArgument, "supersampling factor " + std::to_string(k) + " is outside 1.." +
                                                       std::to_string(kMaxSupersample));
  if (Error e = validateCamera(camera)) return e;
  const std::uint64_t W = std::uint64_t{camera.width} * k, H = std::uint64_t{camera.height} * k;
  if (W > kMaxImageSide || H > kMaxImageSide || W * H > kMaxImagePixels)
    return Error::make(ErrorCode::InvalidArgument, "supersampling " + std::to_string(k) + "x" + std::to_string(k) +
                                                       " of a " + sizeText(camera.width, camera.height) +
                                                       " image renders " + sizeText(W, H) +
                                                       " samples, beyond the renderers' limit of " +
                                                       std::to_string(kMaxImageSide) + " per side and 2^26 in all");
  return {};
}

Error boxFilterFrame(const Frame& big, unsigned k, unsigned max_threads, Frame* out) {
  if (k < 1 || k > kMaxSupersample)
    return Error::make(ErrorCode::InvalidArgument, "supersampling factor " + std::to_string(k) + " is outside 1.." +
                                                       std::to_string(kMaxSupersample));
  if (big.width == 0 || big.height == 0 || big.width % k != 0 || big.height % k != 0)
    return Error::make(ErrorCode::InvalidArgument, "a " + sizeText(big.width, big.height) +
                                                       " frame does not divide into " + std::to_string(k) + "x" +
                                                       std::to_string(k) + " blocks");
  const std::size_t n = static_cast<std::size_t>(big.width) * big.height;
  const bool depth = !big.depth.empty(), ids = !big.ids.empty();
  if (big.color.size() != 3 * n || big.coverage.size() != n || (depth && big.depth.size() != n) ||
      (ids && big.ids.size() != n))
    return Error::make(ErrorCode::InvalidArgument,
                       "the frame's buffers do not match its " + sizeText(big.width, big.height) + " size");

  const std::uint32_t W = big.width / k, H = big.height / k;
  prepareFrame(W, H, depth, ids, out);
  const std::array<double, 256>& lin = decode8();
  const double inv = 1.0 / static_cast<double>(k * k);
  forEachTile(W, H, max_threads, [&](std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1) {
    for (std::uint32_t y = y0; y < y1; ++y) {
      for (std::uint32_t x = x0; x < x1; ++x) {
        double sum[3] = {0.0, 0.0, 0.0};
        bool covered = false;
        float nearest = std::numeric_limits<float>::infinity();
        std::uint32_t id = 0;
        bool haveId = false;
        for (std::uint32_t j = 0; j < k; ++j) {
          const std::size_t row = static_cast<std::size_t>(y * k + j) * big.width + std::size_t{x} * k;
          for (std::uint32_t i = 0; i < k; ++i) {
            const std::size_t s = row + i;
            for (std::size_t c = 0; c < 3; ++c) sum[c] += lin[big.color[3 * s + c]];
            if (!big.coverage[s]) continue;
            covered = true;
            const float d = depth ? big.depth[s] : 0.0f;
            if (!haveId || d < nearest) {  // strict: ties keep the first sample in row-major order
              nearest = d;
              if (ids) id = big.ids[s];
              haveId = true;
            }
          }
        }
        const std::size_t p = static_cast<std::size_t>(y) * W + x;
        for (std::size_t c = 0; c < 3; ++c) {
          const float v = linearToSrgbTable(static_cast<float>(sum[c] * inv));
          out->color[3 * p + c] = static_cast<std::uint8_t>(std::round(std::min(std::max(v, 0.0f), 1.0f) * 255.0f));
        }
        out->coverage[p] = covered ? 1 : 0;
        if (depth && covered) out->depth[p] = nearest;
        if (ids) out->ids[p] = id;
      }
    }
  });
  out->stats = big.stats;
  out->stats.pixels_covered = static_cast<std::uint64_t>(std::count(out->coverage.begin(), out->coverage.end(), 1));
  return {};
}

Error renderSupersampled(Renderer& renderer, const SvoObject& object, const Camera& camera,
                         const RenderOptions& options, unsigned k, Frame* frame) {
  const auto start = std::chrono::steady_clock::now();
  if (Error e = validateSupersample(camera, k)) return e;
  if (k == 1) return renderer.render(object, camera, options, frame);
  Camera bigCam = camera;
  bigCam.width = camera.width * k;
  bigCam.height = camera.height * k;
  // Shift and jitter are in pixels of the image: k sample pixels each.
  bigCam.shift_x = camera.shift_x * k;
  bigCam.shift_y = camera.shift_y * k;
  bigCam.jitter_x = camera.jitter_x * k;
  bigCam.jitter_y = camera.jitter_y * k;
  RenderOptions o = options;
  o.want_depth = options.want_depth || options.want_ids;
  Frame big;
  if (Error e = renderer.render(object, bigCam, o, &big)) return e;
  if (Error e = boxFilterFrame(big, k, options.max_threads, frame)) return e;
  if (!options.want_depth) frame->depth.clear();
  frame->stats.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return {};
}

}  // namespace svo::runtime
