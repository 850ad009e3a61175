// The moving-camera stability measure (image_metrics.h: excess change per covered pixel against
// a reference on the same path, detrended, pops) validated on rendered fly-throughs (issue 18):
// on a slow dolly where the drawn voxels are 2 to 4 px, discrete switching with the level
// following the distance pops at every level switch and nowhere else, while sequences that
// change smoothly score flat. (Not asserted: the paper's transition at the continuous lambda on
// this path had one pop, frame 16, score 5.1, when this test was written.)
#include "shapes.h"
#include "svo/runtime/camera.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/supersample.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr std::uint32_t kW = 128, kH = 96;
constexpr double kFov = 40.0;
constexpr int kFrames = 81;

// The sphere shell at 128^3 in the cube [-1,1]^3 (root size 2, levels 0..7, radius 0.8).
const SvoObject& sphere() {
  static const SvoObject o = test::toObject(test::sphereShell(128), "sphere128");
  return o;
}

// The screen-error lambda for voxels of p_target = 2 sqrt 2 px: level L's voxels (2 / 2^L world
// units) cover 2 / 2^L * H / (2 d tan(fov/2)) px, so lambda = log2(2 H / (2 d tan(fov/2) p)).
// The dolly runs lambda from 2.305 to 4.705 in 80 steps of 0.03 (2% closer a frame; the sphere
// grows from 11 to 58 px tall), so the level that rounds lambda (round half up, the discrete
// transition's Nearest rule) draws voxels of 2 to 4 px and switches at frames 7 (lambda
// 2.515), 40 (3.505) and 74 (4.525). The finest level's voxels are 0.1 to 0.6 px. (A faster
// dolly, 0.08 a frame, hid the 4 -> 5 switch: the camera's own change per frame was as large.)
double lambdaAt(int k) { return 2.305 + 0.03 * k; }
const double kTarget = 2.0 * std::sqrt(2.0);

Camera cameraAt(int k) {
  const double tanHalf = std::tan(0.5 * kFov * 3.14159265358979323846 / 180.0);
  const double d = 2.0 * kH / (2.0 * tanHalf * kTarget * std::pow(2.0, lambdaAt(k)));
  Camera c = defaultCamera(sphere().bounds(), kW, kH, kFov);
  c.eye = c.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * d;
  return c;
}

std::vector<Frame> render(Transition t, bool finest, unsigned ssaa = 1) {
  CpuRenderer r;
  std::vector<Frame> seq;
  for (int k = 0; k < kFrames; ++k) {
    RenderOptions o;
    o.transition = t;
    o.rounding = Rounding::Nearest;
    o.lambda = finest ? static_cast<double>(sphere().finestLevel()) : lambdaAt(k);
    Frame f;
    EXPECT_EQ(renderSupersampled(r, sphere(), cameraAt(k), o, ssaa, &f).message, "");
    seq.push_back(std::move(f));
  }
  return seq;
}

// The reference: the finest level with 4x4 samples per pixel. At 1 sample its voxels (0.1 to
// 0.6 px here) alias, and single frames flicker by more than a level switch of the drawn 2-4 px
// voxels changes (measured: 7 to 10 false pops per sequence against it).
const std::vector<Frame>& finestSeq() {
  static const std::vector<Frame> s = render(Transition::Discrete, true, 4);
  return s;
}

// Frames of the pops (entry k of the series is frame k + 1).
std::vector<int> popFrames(const char* what, const std::vector<Frame>& seq, const std::vector<Frame>& ref,
                           StabilityResult* out) {
  const std::vector<double> e = changeExcesses(seq, ref);
  EXPECT_EQ(e.size(), static_cast<std::size_t>(kFrames - 1));
  *out = stabilityPops(e);
  std::vector<int> f;
  std::string list;
  for (std::size_t p : out->pops) {
    f.push_back(static_cast<int>(p) + 1);
    list += " " + std::to_string(p + 1);
  }
  std::printf("%s against the finest level: pops [%s ], peak score %.1f, MAD of r %.3g\n", what, list.c_str(),
              out->peak_score, out->residual_mad);
  return f;
}

std::string describe(const StabilityResult& s) {
  std::string d = "scores:";
  for (std::size_t k = 0; k < s.score.size(); ++k) d += " " + std::to_string(k + 1) + ":" + std::to_string(s.score[k]);
  return d;
}

}  // namespace

TEST(FlythroughStability, DiscreteDollyPopsAtEveryLevelSwitchOnly) {
  std::vector<int> switches;
  for (int k = 1; k < kFrames; ++k)
    if (std::floor(lambdaAt(k) + 0.5) != std::floor(lambdaAt(k - 1) + 0.5)) switches.push_back(k);
  ASSERT_EQ(switches, (std::vector<int>{7, 40, 74}));
  const std::vector<Frame> discrete = render(Transition::Discrete, false);
  for (int s : switches) ASSERT_NE(discrete[s - 1].stats.drawn_level, discrete[s].stats.drawn_level) << s;
  StabilityResult st;
  const std::vector<int> pops = popFrames("discrete", discrete, finestSeq(), &st);
  for (int s : switches)
    EXPECT_NE(std::find(pops.begin(), pops.end(), s), pops.end()) << "switch at frame " << s << " not flagged; "
                                                                   << describe(st);
  for (int p : pops) {
    bool near = false;
    for (int s : switches) near = near || std::abs(p - s) <= 1;
    EXPECT_TRUE(near) << "pop at frame " << p << " is no level switch; " << describe(st);
  }
}

// The finest level at 1 sample per pixel against the reference (itself at 4x4 samples): no
// level changes along the path, they differ only by aliasing, so nothing may pop.
TEST(FlythroughStability, FinestLevelAgainstItsSupersampledSelfIsFlat) {
  StabilityResult st;
  EXPECT_TRUE(popFrames("finest, 1 spp", render(Transition::Discrete, true, 1), finestSeq(), &st).empty())
      << describe(st);
}

// The cross-fade at the continuous lambda blends levels L and L+1 by w = lambda - L, which
// moves by 0.03 a frame: the change of a level is spread over 33 frames, so it is smooth and
// nothing may pop (its level pairs change where w wraps from 1 to 0, where both blends are the
// same image: level L+1 drawn alone).
TEST(FlythroughStability, CrossFadeAtContinuousLambdaIsFlat) {
  StabilityResult st;
  EXPECT_TRUE(popFrames("cross-fade", render(Transition::CrossFade, false), finestSeq(), &st).empty()) << describe(st);
}

