// LodController::setParams (runtime/include/svo/runtime/lod.h): parameters change at run time
// without losing the smoothing, and a camera cut does not pop (lambda moves within the slew
// limit, also when the cut changes the fov and the controller recalibrates).
#include "test_lod_util.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace svo;
using namespace svo::runtime;
using namespace svo::lodtest;

namespace {

// Largest |lambda_k - lambda_k-1| over the run.
double maxStep(const std::vector<double>& v) {
  double m = 0.0;
  for (std::size_t i = 1; i < v.size(); ++i) m = std::max(m, std::fabs(v[i] - v[i - 1]));
  return m;
}

// Evaluates `frames` frames of a static camera, rendering each at its lambda.
std::vector<double> run(const SvoObject& obj, Renderer& r, LodController& c, const Camera& cam, int frames,
                        Frame* frame, std::vector<LodStats>* stats = nullptr) {
  std::vector<double> out;
  for (int i = 0; i < frames; ++i) {
    double lambda = -1.0;
    LodStats st;
    const std::string e = c.evaluate(cam, frame->width ? frame : nullptr, &lambda, &st).message;
    EXPECT_EQ(e, "");
    if (!e.empty()) break;
    out.push_back(lambda);
    if (stats) stats->push_back(st);
    RenderOptions o;
    o.lambda = lambda;
    EXPECT_EQ(r.render(obj, cam, o, frame).message, "");
  }
  return out;
}

}  // namespace

// A static camera settles; then the pixel target goes from 1 to 4 px (the target falls by two
// levels; the fill policies' rates by 16x): no recalibration, lambda ramps down from where it was, every frame within the slew
// limit, and settles two levels lower. Back to 1 px with a smaller slew limit: the new limit
// holds from the first frame.
TEST(LodSetParams, KeepsSmoothingAndRampsWithinTheNewSlew) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  for (const Config& cfg : allConfigs(false)) {
    LodController c(obj, cfg.params, &r);
    ASSERT_EQ(c.error(), "");
    const Camera cam = atDistance(obj, 6.0, {0.3, 0.4, 1.0});
    Frame frame;
    const std::vector<double> settled = run(obj, r, c, cam, 8, &frame);
    ASSERT_EQ(settled.size(), 8u);
    const double before = settled.back();

    LodParams p = c.params();
    p.pixel_target = 4.0;
    p.distance.spacing = obj.cellSize(0) * 0.5;  // the linear distance form: a target change too
    p.fill.max_rate = 16.0 * 6.0;                // fill policies: nodes may grow 16x larger
    p.fill.min_rate = 16.0;
    ASSERT_FALSE(c.setParams(p)) << cfg.name;
    EXPECT_EQ(c.params().pixel_target, 4.0);
    std::vector<LodStats> st;
    std::vector<double> down = run(obj, r, c, cam, 30, &frame, &st);
    ASSERT_EQ(down.size(), 30u);
    for (const LodStats& s : st) EXPECT_FALSE(s.flags & kLodCalibrated) << cfg.name;
    down.insert(down.begin(), before);
    EXPECT_LE(maxStep(down), 0.25 + 1e-9) << cfg.name;
    EXPECT_LT(down.back(), before - 0.5) << cfg.name << ": the coarser target was reached";
    // Settled: constant over the last frames.
    EXPECT_NEAR(down.back(), down[down.size() - 5], 1e-9) << cfg.name;

    p = cfg.params;
    p.max_lambda_step = 0.1;
    ASSERT_FALSE(c.setParams(p)) << cfg.name;
    std::vector<double> up = run(obj, r, c, cam, 40, &frame);
    up.insert(up.begin(), down.back());
    EXPECT_LE(maxStep(up), 0.1 + 1e-9) << cfg.name;
    // Eq. 5 keeps a fill level while its node covers min_rate .. max_rate pixels (about 1.3
    // levels): a fill policy need not climb back to where it started.
    const bool fill = cfg.params.policy == LodPolicy::FillApprox || cfg.params.policy == LodPolicy::FillAccurate;
    EXPECT_GT(up.back(), down.back() + (fill ? 0.05 : 0.5)) << cfg.name;
  }
}

// Bad parameters are refused with a sentence and change nothing; fill-accurate without a
// renderer needs frame reuse; a controller built with bad parameters becomes usable.
TEST(LodSetParams, ValidatesAndChangesNothingOnFailure) {
  SvoObject obj = test::toObject(test::sphereShell(32), "sphere32");
  LodController c(obj, LodParams{});
  const Camera cam = atDistance(obj, 6.0, {0.3, 0.4, 1.0});
  double l0 = -1.0;
  ASSERT_EQ(c.evaluate(cam, nullptr, &l0).message, "");
  LodParams bad;
  bad.pixel_target = -1.0;
  const Error e = c.setParams(bad);
  EXPECT_TRUE(e);
  EXPECT_EQ(e.code, ErrorCode::InvalidArgument);
  EXPECT_NE(e.message.find("pixel target"), std::string::npos) << e.message;
  EXPECT_EQ(c.params().pixel_target, 1.0);
  LodParams fa;
  fa.policy = LodPolicy::FillAccurate;
  EXPECT_TRUE(c.setParams(fa)) << "no renderer, no reuse";
  EXPECT_EQ(c.params().policy, LodPolicy::ScreenError);
  double l1 = -1.0;
  ASSERT_EQ(c.evaluate(cam, nullptr, &l1).message, "");
  EXPECT_EQ(l1, l0);

  LodController broken(obj, bad);
  EXPECT_NE(broken.error(), "");
  ASSERT_FALSE(broken.setParams(LodParams{}));
  EXPECT_EQ(broken.error(), "");
  EXPECT_EQ(broken.evaluate(cam, nullptr, &l1).message, "");
}

// Switching the policy at run time (screen error -> fill-approx -> distance) ramps too.
TEST(LodSetParams, PolicySwitchDoesNotPop) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  LodController c(obj, LodParams{}, &r);
  const Camera cam = atDistance(obj, 4.0, {0.3, 0.4, 1.0});
  Frame frame;
  std::vector<double> all = run(obj, r, c, cam, 5, &frame);
  LodParams p;
  p.policy = LodPolicy::FillApprox;
  ASSERT_FALSE(c.setParams(p));
  for (double l : run(obj, r, c, cam, 20, &frame)) all.push_back(l);
  p.policy = LodPolicy::Distance;  // linear Eq. 2: far coarser at this distance
  ASSERT_FALSE(c.setParams(p));
  const double beforeDistance = all.back();
  for (double l : run(obj, r, c, cam, 30, &frame)) all.push_back(l);
  EXPECT_LE(maxStep(all), 0.25 + 1e-9);
  EXPECT_GT(std::fabs(all.back() - beforeDistance), 0.5) << "the distance policy's own target was reached";
}

// A camera cut from 3 to 40 units (four levels) and back, every policy: lambda moves within the
// slew limit every frame. The same cut with a new fov makes the controller recalibrate; that
// frame is slew-limited too.
TEST(LodSetParams, CameraCutMovesWithinTheSlewLimit) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  for (bool fovChange : {false, true}) {
    for (const Config& cfg : allConfigs(false)) {
      LodController c(obj, cfg.params, &r);
      Frame frame;
      const Camera nearCam = atDistance(obj, 3.0, {0.3, 0.4, 1.0});
      Camera farCam = atDistance(obj, 40.0, {-0.5, 0.2, 1.0});
      if (fovChange) farCam.fov_deg = 25.0;
      std::vector<double> all = run(obj, r, c, nearCam, 6, &frame);
      std::vector<LodStats> st;
      for (double l : run(obj, r, c, farCam, 25, &frame, &st)) all.push_back(l);
      if (fovChange) {
        EXPECT_TRUE(st[0].flags & kLodCalibrated) << cfg.name;
      }
      for (double l : run(obj, r, c, nearCam, 25, &frame)) all.push_back(l);
      EXPECT_LE(maxStep(all), 0.25 + 1e-9) << cfg.name << (fovChange ? " (fov change)" : "");
    }
  }
}
