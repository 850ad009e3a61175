// svo/runtime/image_metrics.h
// Brief: image comparisons and coverage topology used to test and measure transitions
// (../shared/MEASURE.md: step differences, continuity ratio, holes and detached fragments).
// All functions are pure and deterministic; images are Frame buffers of equal size.
#pragma once

#include "svo/runtime/renderer.h"

#include <cstdint>
#include <vector>

namespace svo::runtime {

// Mean absolute difference of the sRGB8 colour channels, in [0,1] (255 = 1).
double meanAbsDiff(const Frame& a, const Frame& b);

// PSNR of the sRGB8 colour channels in dB, 10 log10(1 / MSE) on [0,1] values; +inf if equal.
double psnrSrgb(const Frame& a, const Frame& b);

struct PixelDiff {
  std::uint64_t pixels_over = 0;    // pixels where some channel differs by more than the tolerance
  std::uint64_t pixels_differ = 0;  // pixels where some channel differs at all
  int max_channel_diff = 0;         // in 8-bit steps
  std::uint64_t coverage_differ = 0;  // pixels covered in exactly one of the two
  std::uint64_t covered_union = 0;    // pixels covered in either
};
// `tolerance` in 8-bit steps (1 = 1/255).
PixelDiff comparePixels(const Frame& a, const Frame& b, int tolerance);

// C = max_k S_k / mean_k S_k over step differences (0 when all steps are 0).
double continuityRatio(const std::vector<double>& steps);

struct CoverageTopology {
  std::uint64_t components = 0;     // 8-connected components of covered pixels
  std::uint64_t largest = 0;        // pixels of the largest component
  std::uint64_t fragments = 0;      // components other than the largest (detached fragments)
  std::uint64_t fragment_pixels = 0;
  std::uint64_t holes = 0;          // 4-connected background components not reaching the border
  std::uint64_t hole_pixels = 0;
};
// `coverage`: width*height bytes, non-zero = covered.
CoverageTopology coverageTopology(const std::vector<std::uint8_t>& coverage, std::uint32_t width,
                                  std::uint32_t height);

// Holes and fragments of a frame that neither end point of a transition has: a hole component
// of `frame` is new when none of its pixels is a hole pixel of `endA` or `endB`; a fragment
// component is new when none of its pixels is a fragment pixel of `endA` or `endB`.
struct TopologyChange {
  std::uint64_t new_holes = 0;
  std::uint64_t new_hole_pixels = 0;
  std::uint64_t new_fragments = 0;
  std::uint64_t new_fragment_pixels = 0;
};
TopologyChange topologyChange(const std::vector<std::uint8_t>& frame, const std::vector<std::uint8_t>& endA,
                              const std::vector<std::uint8_t>& endB, std::uint32_t width, std::uint32_t height);

}  // namespace svo::runtime
