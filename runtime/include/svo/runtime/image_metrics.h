// svo/runtime/image_metrics.h
// Brief (measurement helper: used by the tools, tests and benchmarks; an application does not need it): image comparisons and coverage topology used to test and measure transitions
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

// Structural similarity (Wang, Bovik, Sheikh, Simoncelli 2004) of the sRGB8 colour channels as
// [0,1] values (255 = 1; sRGB-encoded, not linearised): an 11x11 Gaussian window with sigma
// 1.5 (weights normalised to sum 1), K1 = 0.01, K2 = 0.03, L = 1, i.e. C1 = (K1 L)^2,
// C2 = (K2 L)^2, evaluated at every window position that lies wholly inside the image (the
// paper's "valid" region), averaged over those positions and then over the three channels
// (per channel, as scikit-image's channel_axis mode; not on luminance). 1 for identical
// images. NaN when the sizes differ or an image is smaller than 11x11.
double ssim(const Frame& a, const Frame& b);

// Intersection over union of the coverage masks, |A and B| / |A or B|; 1 when neither covers
// a pixel. NaN when the sizes differ.
double coverageIoU(const Frame& a, const Frame& b);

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

// Temporal error of one frame of a sequence against a reference sequence on the same path
// (../shared/MEASURE.md, fly-through): TE_t = mean over pixels and colour channels of
// |(I_t - I_{t-1}) - (R_t - R_{t-1})| on sRGB8 values as [0,1] (255 = 1). It is 0 when the
// sequence changes from frame to frame exactly as the reference does. NaN when sizes differ.
double temporalError(const Frame& prevI, const Frame& curI, const Frame& prevR, const Frame& curR);

// TE_t for t = 1 .. n-1 (n - 1 values; entry k is TE of frame k+1). Both sequences must have
// the same length and frame sizes; otherwise the result is empty.
std::vector<double> temporalErrors(const std::vector<Frame>& seq, const std::vector<Frame>& ref);

// Median and median absolute deviation (raw, not scaled to a normal sigma) of `values`; for
// an even count the median is the mean of the two middle values. Both 0 when empty.
struct RobustSpread {
  double median = 0.0;
  double mad = 0.0;
};
RobustSpread robustSpread(std::vector<double> values);

// Pop detector: indices k of `values` (e.g. temporalErrors) with values[k] strictly above
// median + k_mad * MAD (MEASURE.md: k_mad = 5). A sequence whose values are all equal has none.
std::vector<std::size_t> detectPops(const std::vector<double>& values, double k_mad = 5.0);

// ---- Stability along a moving camera (docs/BENCHMARKS.md "Metrics", issue 18)
//
// TE_t grows with the object's screen size, so on a dolly its last frames exceed median + 5 MAD
// whatever the transition. The measure below removes both effects. Per frame t >= 1:
//   c_I(t) = sum over pixels of (1/3) sum_c |I_t - I_t-1| / 255, over A_I(t) = the pixels covered
//            in I_t-1 or I_t (the tested sequence's change per covered pixel, [0,1] units),
//   c_R(t) = the same of the reference R on the same camera path,
//   e_t    = c_I(t) - c_R(t) (the excess change; 0 where an area is 0 its c is 0).
// The camera's motion changes both sequences alike and cancels; a level switch adds the change
// between the levels to c_I of one frame. e_t is detrended by a robust local line (Theil-Sen
// over the frames t-h .. t+h that exist, window W = 2h + 1, default 9):
//   b_t = median over pairs i < j of the window of (e_j - e_i) / (j - i),
//   m_t = median over j of the window of e_j - b_t (j - t),
//   r_t = e_t - m_t (the residual),
// so a steady approach (e changing smoothly, also at the ends of the path where the window is
// cut) scores about 0, and a jump of one frame keeps its height (the medians ignore it). The
// residuals are compared with their neighbourhood (frames t-g .. t+g that exist, W_s = 2g + 1,
// default 15; the noise of a small object's first frames is larger than that of the rest):
//   s_t = max(MAD of r over the neighbourhood, floor) (raw MAD; floor default 0.2/255: a pop must
//         rise at least 1/255 per covered pixel at k = 5, so a flat sequence does not flag
//         8-bit noise),
//   z_t = (r_t - median of r over the neighbourhood) / s_t (the score),
// and a pop is a frame with z_t > k (default 5).

struct FrameChange {
  double seq = 0.0, ref = 0.0;   // c_I(t), c_R(t)
  double excess = 0.0;           // e_t = c_I(t) - c_R(t)
  std::uint64_t area_seq = 0, area_ref = 0;  // A_I(t), A_R(t)
};
// The change of frame t (see above). All NaN when the frames' sizes differ.
FrameChange frameChange(const Frame& prevI, const Frame& curI, const Frame& prevR, const Frame& curR);

// e_t for t = 1 .. n-1 of two sequences (entry k is frame k+1); empty when the lengths or the
// frame sizes differ.
std::vector<double> changeExcesses(const std::vector<Frame>& seq, const std::vector<Frame>& ref);

// m_t of every frame (see above); window >= 1, an even window counts as window + 1. Same
// length as `values`. A linear sequence is its own trend.
std::vector<double> localTrend(const std::vector<double>& values, std::size_t window);

struct StabilityParams {
  std::size_t window = 9;          // detrending window W (frames)
  std::size_t spread_window = 15;  // neighbourhood W_s of the spread (frames)
  double k_mad = 5.0;              // pop threshold k in spreads above the neighbourhood's median
  double mad_floor = 0.2 / 255.0;  // lower bound of the spread
};

struct StabilityResult {
  std::vector<double> excess;    // e_t as given
  std::vector<double> trend;     // m_t
  std::vector<double> residual;  // r_t = e_t - m_t
  std::vector<double> spread;    // s_t
  std::vector<double> score;     // z_t
  double residual_median = 0.0;  // median and MAD of r over the whole path (for reports)
  double residual_mad = 0.0;
  double peak_score = 0.0;       // max z_t (0 when empty)
  std::vector<std::size_t> pops; // indices t of `excess` with z_t > k
};
// Detrends `excess` (e.g. changeExcesses) and flags the pops (see above).
StabilityResult stabilityPops(const std::vector<double>& excess, const StabilityParams& params = {});

}  // namespace svo::runtime
