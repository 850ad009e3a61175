// LOD evaluation and calibration (runtime/include/svo/runtime/lod.h): the paper's equations,
// the two minimum-depth searches, the boundary conditions, degenerate inputs, and stability of
// every policy under a static camera, a dolly and an orbit.
#include "test_lod_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

using namespace svo;
using namespace svo::runtime;
using namespace svo::lodtest;

// ---- Equations ---------------------------------------------------------------------------------

// The paper's worked example of Eq. 2: N = 4, x = 2, dist = 2.5 gives lambda = 2.75.
TEST(LodEquations, DistanceWorkedExample) {
  SvoObject obj = test::toObject(test::sphereShell(16), "sphere16");
  ASSERT_EQ(obj.finestLevel(), 4u);
  LodParams p;
  p.policy = LodPolicy::Distance;
  p.distance.levels = 4.0;
  p.distance.spacing = 2.0;
  p.hysteresis_up = p.hysteresis_down = 0.0;
  LodController c(obj, p);
  ASSERT_EQ(c.error(), "");
  // The worked example sits on the +z axis through the bounds' centre: the front view.
  Camera cam = frontCamera(obj.bounds(), 160, 120, 40.0);
  cam.eye = cam.target + glm::dvec3(0.0, 0.0, 2.5);
  EXPECT_NEAR(c.distanceLambda(cam), 2.75, 1e-9);
  double lambda = -1.0;
  LodStats st;
  ASSERT_EQ(c.evaluate(cam, nullptr, &lambda, &st).message, "");
  EXPECT_NEAR(lambda, 2.75, 1e-9);
  EXPECT_TRUE(st.flags & kLodCalibrated);
  // Clamped to [0, N].
  cam.eye = cam.target + glm::dvec3(0.0, 0.0, 0.5);
  EXPECT_NEAR(c.distanceLambda(cam), 3.75, 1e-9);
  cam.eye = cam.target + glm::dvec3(0.0, 0.0, 9.0);
  EXPECT_EQ(c.distanceLambda(cam), 0.0);
  cam.eye = cam.target + glm::dvec3(0.0, 0.0, 1e-3);
  EXPECT_NEAR(c.distanceLambda(cam), 4.0 - 5e-4, 1e-9);
}

// Log2 distance form and screen error follow lambda = log2(S H / (2 d tan(fovy/2) p)).
TEST(LodEquations, Log2AndScreenErrorFormula) {
  SvoObject obj = test::toObject(test::solidBox(32), "box32");
  const double S = obj.cellSize(0);
  const Bounds b = obj.bounds();
  for (double p : {1.0, 0.5, 2.0}) {
    LodParams lp;
    lp.pixel_target = p;
    lp.distance.form = DistanceForm::Log2;
    LodController c(obj, lp);
    ASSERT_EQ(c.error(), "");
    Camera cam = frontCamera(b, 160, 120, 30.0);  // on the +z axis through the centre
    const double d = 40.0;
    cam.eye = cam.target + glm::dvec3(0.0, 0.0, d);
    const double t = std::tan(30.0 * 3.14159265358979323846 / 360.0);
    const double zNear = d - (static_cast<double>(b.max.z) - static_cast<double>(b.center().z));
    EXPECT_NEAR(c.screenErrorLambda(cam), std::log2(S * 120.0 / (2.0 * zNear * t * p)), 1e-5);
    EXPECT_NEAR(c.distanceLambda(cam), std::log2(S * 120.0 / (2.0 * d * t * p)), 1e-5);
  }
  // Inside the bounds the nearest voxels are at depth 0: the finest level.
  LodController c(obj, LodParams{});
  Camera in = frontCamera(b, 160, 120, 60.0);
  in.eye = glm::dvec3(b.center());
  in.target = in.eye + glm::dvec3(0.0, 0.0, -1.0);
  EXPECT_EQ(c.screenErrorLambda(in), static_cast<double>(obj.finestLevel()));
}

// Eq. 4 with the geometric-series denominator, paper parameters and defaults.
TEST(LodEquations, FillRateWeight) {
  const FillRateParams paper = FillRateParams::paper();
  EXPECT_DOUBLE_EQ(fillRateWeight(paper, 16.0, 4, 4), 1.0);   // N - L = 0: sum = 1
  EXPECT_DOUBLE_EQ(fillRateWeight(paper, 8.0, 3, 4), 0.25);   // 8 / (16 * 2)
  EXPECT_DOUBLE_EQ(fillRateWeight(paper, 24.0, 2, 4), 0.5);   // 24 / (16 * 3)
  EXPECT_DOUBLE_EQ(fillRateWeight(paper, 1e6, 0, 4), 1.0);    // clamped
  EXPECT_DOUBLE_EQ(fillRateWeight(paper, 0.0, 0, 4), 0.0);
  FillRateParams x2 = paper;
  x2.x = 2.0;
  EXPECT_DOUBLE_EQ(fillRateWeight(x2, 56.0, 2, 4), 0.5);  // 56 / (16 * (1 + 2 + 4))
  const FillRateParams def;
  for (std::uint32_t l = 0; l <= 6; ++l) EXPECT_DOUBLE_EQ(fillRateWeight(def, 3.0, l, 6), 0.5);  // x = 0
}

TEST(LodEquations, ParameterValidation) {
  LodParams p;
  EXPECT_EQ(validateLodParams(p).message, "");
  p.fill.max_rate = 3.0;  // < 4 x min_rate: a rise would be undone at once
  EXPECT_NE(validateLodParams(p).message.find("max-rate"), std::string::npos);
  p = LodParams{};
  p.pixel_target = 0.0;
  EXPECT_NE(validateLodParams(p).message, "");
  p = LodParams{};
  p.max_lambda_step = -0.5;
  EXPECT_NE(validateLodParams(p).message.find("max lambda step"), std::string::npos);
  p.max_lambda_step = std::nan("");
  EXPECT_NE(validateLodParams(p).message, "");
  p = LodParams{};
  p.approx_samples = 0;
  EXPECT_NE(validateLodParams(p).message.find("fill-approx samples"), std::string::npos);
  p = LodParams{};
  p.hysteresis_down = std::nan("");
  EXPECT_NE(validateLodParams(p).message, "");
  p.hysteresis_down = -1.0;
  EXPECT_EQ(hysteresisUp(p), 0.05);
  EXPECT_EQ(hysteresisDown(p), 0.15);
  p.policy = LodPolicy::FillAccurate;
  EXPECT_EQ(hysteresisUp(p), 0.1);
  EXPECT_EQ(hysteresisDown(p), 0.7);
  SvoObject obj = test::toObject(test::solidBox(16), "box16");
  LodParams acc;
  acc.policy = LodPolicy::FillAccurate;
  LodController c(obj, acc, nullptr);  // no renderer, no reuse
  EXPECT_NE(c.error(), "");
  double lambda = 0.0;
  EXPECT_EQ(c.evaluate(defaultCamera(obj.bounds(), 64, 48), nullptr, &lambda).message, c.error());
  LodPolicy pol;
  EXPECT_TRUE(parseLodPolicy("fill-accurate", &pol));
  EXPECT_EQ(pol, LodPolicy::FillAccurate);
  EXPECT_FALSE(parseLodPolicy("fill", &pol));
}

// Eq. 5 along a dolly in and back out with fill-approx: y follows Eq. 4 for the level in use,
// the level rises only with y = 1 and falls only with a fill rate below min_rate.
TEST(LodEquations, FillRateFunctionDrivesLevel) {
  SvoObject obj = test::toObject(test::solidBox(64), "box64");
  CpuRenderer r;
  LodParams p;
  p.policy = LodPolicy::FillApprox;
  p.hysteresis_up = p.hysteresis_down = 0.0;
  p.min_frames_per_level = 0;
  p.max_voxels_per_pixel = 0.0;
  LodController c(obj, p, &r);
  std::vector<Camera> path;
  for (int k = 0; k <= 60; ++k) path.push_back(atDistance(obj, 40.0 * std::pow(0.93, k), {0.3, 0.4, 1.0}));
  for (int k = 59; k >= 0; --k) path.push_back(path[static_cast<std::size_t>(k)]);
  const PathRun run = runPath(obj, r, c, path, /*render=*/false);
  int ups = 0, downs = 0;
  for (std::size_t i = 1; i < run.stats.size(); ++i) {
    const LodStats& s = run.stats[i];
    const LodStats& prev = run.stats[i - 1];
    ASSERT_FALSE(s.flags & (kLodFallback | kLodCalibrated)) << i;
    EXPECT_DOUBLE_EQ(s.weight, fillRateWeight(p.fill, s.fill_rate, s.level, obj.finestLevel())) << i;
    const double expect = s.level >= obj.finestLevel() ? double(obj.finestLevel())
                                                       : s.level + std::min(s.weight, 1.0 - 1e-6);
    EXPECT_NEAR(s.target, expect, 1e-12) << i;
    if (s.flags & kLodLevelUp) {
      ++ups;
      EXPECT_GT(s.level, prev.level);  // one level, or more when the finer one still asks for it
      // The previous level's rate would have reached max_rate this frame: its children cover
      // about a quarter of it and are not below min_rate.
      EXPECT_GE(s.fill_rate, p.fill.min_rate) << i;
    }
    if (s.flags & kLodLevelDown) {
      ++downs;
      EXPECT_LT(s.level, prev.level);
      EXPECT_LT(s.weight, 1.0) << i;
    }
    if (!(s.flags & (kLodLevelUp | kLodLevelDown))) {
      EXPECT_EQ(s.level, prev.level) << i;
    }
  }
  EXPECT_GE(ups, 3);
  EXPECT_GE(downs, 3);
}

// Fill-approx counts k x k samples per pixel: the count follows the node's projected area
// (a camera on the z axis sees the near face, a square of side h H / (2 z tan(fovy/2))) to
// within the samples on its border, and along a slow dolly it grows in small steps. With one
// sample per pixel (the paper's count) it moves in jumps of several pixels.
TEST(LodEquations, ApproxFillCountFollowsArea) {
  SvoObject obj = test::toObject(test::solidBox(64), "box64");
  const double t = std::tan(40.0 * 3.14159265358979323846 / 360.0);
  const std::uint32_t level = 3;
  const double h = obj.cellSize(level);
  double maxJump[2] = {0.0, 0.0};
  for (int pass = 0; pass < 2; ++pass) {
    LodParams p;
    p.policy = LodPolicy::FillApprox;
    p.approx_samples = pass == 0 ? 4 : 1;
    LodController c(obj, p);
    ASSERT_EQ(c.error(), "");
    double last = -1.0;
    for (int k = 0; k < 80; ++k) {
      const double dist = 60.0 * std::pow(0.99, k);  // node side 2.1 .. 4.7 px
      const Camera cam = atDistance(obj, dist, {0.0, 0.0, 1.0});
      double fill = -1.0;
      ASSERT_TRUE(c.approxFillRate(cam, level, &fill));
      const double z = dist - 0.5 * h;  // depth of the near face
      const double side = h * 120.0 / (2.0 * z * t);
      if (pass == 0) {
        // 4 samples per pixel axis: within one sample row/column on each side of the square.
        EXPECT_NEAR(fill, side * side, 2.0 * side * 0.25 + 0.0625) << "dist " << dist;
      }
      if (last >= 0.0) {
        EXPECT_GE(fill, last) << "dist " << dist;  // nearer, never smaller
        maxJump[pass] = std::max(maxJump[pass], fill - last);
      }
      last = fill;
    }
  }
  // The dolly grows the area by about 2% a step (0.9 px^2 at most here; 1.25 measured with
  // 4x4 samples, 4 with one).
  EXPECT_LE(maxJump[0], 1.5) << "4x4 samples";
  EXPECT_GE(maxJump[1], 3.0) << "1 sample per pixel: jumps of whole rows and columns";
}

// ---- Calibration (section 6) ---------------------------------------------------------------------

// Calibration starts at the level with the smallest fill rate that is not below min_rate: the
// chosen level's pattern node reaches min_rate and the next finer level's does not.
TEST(LodCalibration, StartsAtSmallestNonNegligibleFillRate) {
  SvoObject obj = test::toObject(test::solidBox(64), "box64");
  CpuRenderer r;
  for (LodPolicy pol : {LodPolicy::FillApprox, LodPolicy::FillAccurate}) {
    for (double dist : {3.0, 8.0, 20.0, 60.0}) {
      LodParams p;
      p.policy = pol;
      LodController c(obj, p, &r);
      const Camera cam = atDistance(obj, dist, {0.3, 0.4, 1.0});
      double lambda = -1.0;
      LodStats st;
      ASSERT_EQ(c.evaluate(cam, nullptr, &lambda, &st).message, "");
      ASSERT_TRUE(st.flags & kLodCalibrated);
      ASSERT_FALSE(st.flags & kLodFallback);
      auto fillAt = [&](std::uint32_t level) {
        double f = -1.0;
        if (pol == LodPolicy::FillApprox) {
          EXPECT_TRUE(c.approxFillRate(cam, level, &f));
        } else {
          DepthIdBuffer b;
          std::uint32_t id = 0;
          EXPECT_EQ(c.depthIdPass(cam, level, &b).message, "");
          EXPECT_TRUE(c.accurateFillRate(b, level, &f, &id));
        }
        return f;
      };
      const std::uint32_t L = st.level;
      EXPECT_EQ(st.fill_rate, fillAt(L));
      EXPECT_GE(st.fill_rate, p.fill.min_rate) << lodPolicyName(pol) << " d=" << dist;
      if (L < obj.finestLevel()) {
        EXPECT_LT(fillAt(L + 1), p.fill.min_rate) << lodPolicyName(pol) << " d=" << dist;
      }
      const double y = fillRateWeight(p.fill, st.fill_rate, L, obj.finestLevel());
      EXPECT_NEAR(lambda, L >= obj.finestLevel() ? double(L) : L + std::min(y, 1.0 - 1e-6), 1e-9);
      if (pol == LodPolicy::FillAccurate) {
        EXPECT_GT(st.passes, L);  // one pass per level scanned
      }
    }
  }
}

// The paper's estimator (the pattern node's own pixels) with min_rate = 1: with one ray per
// pixel a visible node always counts at least one pixel, so calibration picks the finest level
// at any distance. This is why ParentQuarter is the default (docs/LOD.md).
TEST(LodCalibration, PaperNodeEstimatorStartsAtFinest) {
  SvoObject obj = test::toObject(test::solidBox(64), "box64");
  CpuRenderer r;
  LodParams p;
  p.policy = LodPolicy::FillAccurate;
  p.estimator = FillEstimator::Node;
  p.fill = FillRateParams::paper();
  for (double dist : {8.0, 60.0}) {
    LodController c(obj, p, &r);
    double lambda = -1.0;
    ASSERT_EQ(c.evaluate(atDistance(obj, dist, {0.3, 0.4, 1.0}), nullptr, &lambda).message, "");
    EXPECT_EQ(lambda, static_cast<double>(obj.finestLevel())) << dist;
  }
  p.estimator = FillEstimator::ParentQuarter;
  LodController c(obj, p, &r);
  double lambda = -1.0;
  ASSERT_EQ(c.evaluate(atDistance(obj, 60.0, {0.3, 0.4, 1.0}), nullptr, &lambda).message, "");
  EXPECT_LT(lambda, obj.finestLevel() - 2.0);
}

// ---- Depth/id buffer: reduction and atomic minimum agree ----------------------------------------

namespace {
MinDepthPixel bruteMin(const DepthIdBuffer& b) {
  std::uint64_t best = ~std::uint64_t{0};
  for (std::size_t p = 0; p < static_cast<std::size_t>(b.width) * b.height; ++p)
    best = std::min(best, (std::uint64_t{b.rg[2 * p]} << 32) | b.rg[2 * p + 1]);
  MinDepthPixel m;
  m.depth = static_cast<std::uint32_t>(best >> 32);
  m.id = static_cast<std::uint32_t>(best);
  m.found = m.id != 0;
  return m;
}
}  // namespace

TEST(LodDepthId, ReductionEqualsAtomicOnRandomBuffers) {
  std::mt19937 rng(12345);
  const std::pair<std::uint32_t, std::uint32_t> sizes[] = {{1, 1}, {2, 1}, {1, 7}, {3, 5}, {17, 9},
                                                          {160, 120}, {161, 121}, {1280, 720}};
  for (const auto& [w, h] : sizes) {
    for (std::uint64_t stop : {std::uint64_t{1}, std::uint64_t{7}, std::uint64_t{3600}}) {
      for (int trial = 0; trial < 3; ++trial) {
        DepthIdBuffer b;
        b.width = w;
        b.height = h;
        b.rg.resize(2 * std::size_t{w} * h);
        // Few distinct depths so that ties (broken by the smaller id) are common.
        std::uniform_int_distribution<std::uint32_t> depth(100, 100 + static_cast<std::uint32_t>(trial) * 3);
        std::uniform_int_distribution<std::uint32_t> id(1, 5000);
        std::bernoulli_distribution background(trial == 2 ? 0.999 : 0.3);
        for (std::size_t p = 0; p < std::size_t{w} * h; ++p) {
          const bool bg = background(rng);
          b.rg[2 * p] = bg ? kDepthBackground : depth(rng);
          b.rg[2 * p + 1] = bg ? 0u : id(rng);
        }
        const MinDepthPixel brute = bruteMin(b);
        std::uint32_t passes = 0;
        const MinDepthPixel red = minDepthReduction(b, stop, 0, &passes);
        const MinDepthPixel red1 = minDepthReduction(b, stop, 1);
        const MinDepthPixel atom = minDepthAtomic(b);
        for (const MinDepthPixel& m : {red, red1, atom}) {
          EXPECT_EQ(m.found, brute.found) << w << "x" << h;
          EXPECT_EQ(m.depth, brute.depth) << w << "x" << h << " stop " << stop;
          EXPECT_EQ(m.id, brute.id) << w << "x" << h << " stop " << stop;
        }
        // Passes halve until at most `stop` pixels remain.
        std::uint64_t rw = w, rh = h;
        std::uint32_t expect = 0;
        while (rw * rh > stop) {
          rw = (rw + 1) / 2;
          rh = (rh + 1) / 2;
          ++expect;
        }
        EXPECT_EQ(passes, expect);
      }
    }
  }
  // The paper's setting: 1280x720 reduced in 4 passes to 80x45 = 3600 pixels.
  DepthIdBuffer b;
  b.width = 1280;
  b.height = 720;
  b.rg.assign(2 * 1280 * 720, 0);
  for (std::size_t p = 0; p < 1280 * 720; ++p) b.rg[2 * p] = kDepthBackground;
  std::uint32_t passes = 0;
  EXPECT_FALSE(minDepthReduction(b, 3600, 0, &passes).found);
  EXPECT_EQ(passes, 4u);
  EXPECT_FALSE(minDepthAtomic(b).found);
}

// On real depth/id passes: both searches find the same pattern pixel, and the controller gives
// the same lambda, pattern node and fill rate with either, frame by frame.
TEST(LodDepthId, ReductionEqualsAtomicOnRenderedPasses) {
  SvoObject obj = test::toObject(test::tiltedPlate(64), "plate64");
  CpuRenderer r;
  LodController probe(obj, [] { LodParams p; p.policy = LodPolicy::FillAccurate; return p; }(), &r);
  ASSERT_EQ(probe.error(), "");
  const glm::dvec3 dirs[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}, {0.1, -0.9, 0.3}, {1.0, 0.0, 0.05}};
  for (const glm::dvec3& dir : dirs) {
    for (std::uint32_t level = 0; level <= obj.finestLevel(); ++level) {
      const Camera cam = atDistance(obj, 4.0, dir);
      DepthIdBuffer b;
      ASSERT_EQ(probe.depthIdPass(cam, level, &b).message, "");
      const MinDepthPixel brute = bruteMin(b);
      const MinDepthPixel red = minDepthReduction(b, 300);
      const MinDepthPixel atom = minDepthAtomic(b);
      ASSERT_TRUE(brute.found);
      EXPECT_EQ(red.depth, brute.depth);
      EXPECT_EQ(red.id, brute.id);
      EXPECT_EQ(atom.depth, brute.depth);
      EXPECT_EQ(atom.id, brute.id);
      EXPECT_EQ(obj.nodeIds().level(atom.id), level);
    }
  }
  for (bool reuse : {false, true}) {
    LodParams pa;
    pa.policy = LodPolicy::FillAccurate;
    pa.reuse_previous_frame = reuse;
    // This dolly is fast (0.18 levels a frame): with the slew limit the previous frame can lag
    // below Eq. 5's level, and such a frame cannot serve it (a separate pass is rendered).
    pa.max_lambda_step = 0.0;
    LodParams pr = pa;
    pr.use_reduction = true;
    pr.reduction_stop_pixels = 300;
    LodController ca(obj, pa, &r), cr(obj, pr, &r);
    std::vector<Camera> path;
    for (int k = 0; k < 24; ++k) path.push_back(atDistance(obj, 20.0 * std::pow(0.88, k), {0.3 + 0.02 * k, 0.4, 1.0}));
    const PathRun a = runPath(obj, r, ca, path, true), red = runPath(obj, r, cr, path, true);
    for (std::size_t i = 0; i < path.size(); ++i) {
      EXPECT_EQ(a.lambda[i], red.lambda[i]) << i;
      EXPECT_EQ(a.stats[i].pattern_node, red.stats[i].pattern_node) << i;
      EXPECT_EQ(a.stats[i].fill_rate, red.stats[i].fill_rate) << i;
      if (i > 0) {
        EXPECT_GT(red.stats[i].reduction_passes, 0u) << i;
      }
      if (reuse && i > 0) {
        EXPECT_TRUE(a.stats[i].flags & kLodReusedFrame) << i;
      }
    }
  }
}

// The accurate pattern node is the nearest node of the level: its pixels are counted exactly.
TEST(LodDepthId, PatternNodeIsNearestAndCounted) {
  SvoObject obj = test::toObject(test::solidBox(32), "box32");
  CpuRenderer r;
  LodParams p;
  p.policy = LodPolicy::FillAccurate;
  p.estimator = FillEstimator::Node;
  LodController c(obj, p, &r);
  const Camera cam = atDistance(obj, 3.0, {0.4, 0.5, 1.0});
  for (std::uint32_t level = 1; level <= obj.finestLevel(); ++level) {
    Frame f;
    RenderOptions o;
    o.lambda = level;
    o.transition = Transition::Discrete;
    o.rounding = Rounding::Floor;
    ASSERT_EQ(r.render(obj, cam, o, &f).message, "");
    float minDepth = std::numeric_limits<float>::infinity();
    std::uint32_t nearestId = 0;
    for (std::size_t i = 0; i < f.ids.size(); ++i) {
      if (f.ids[i] != 0 && (f.depth[i] < minDepth || (f.depth[i] == minDepth && f.ids[i] < nearestId))) {
        minDepth = f.depth[i];
        nearestId = f.ids[i];
      }
    }
    DepthIdBuffer b;
    ASSERT_EQ(c.depthIdPass(cam, level, &b).message, "");
    double fill = 0.0;
    std::uint32_t pattern = 0;
    ASSERT_TRUE(c.accurateFillRate(b, level, &fill, &pattern));
    // Depth quantisation may merge depths closer than (far - near) / 2^32; the node found is
    // then one of equally near nodes. Count the pixels of the node found.
    const std::size_t count = static_cast<std::size_t>(std::count(f.ids.begin(), f.ids.end(), pattern));
    EXPECT_EQ(fill, static_cast<double>(count));
    const float patternDepth = [&] {
      float d = std::numeric_limits<float>::infinity();
      for (std::size_t i = 0; i < f.ids.size(); ++i)
        if (f.ids[i] == pattern) d = std::min(d, f.depth[i]);
      return d;
    }();
    EXPECT_NEAR(patternDepth, minDepth, 1e-4f * (1.0f + minDepth)) << level;
  }
}

// ---- Boundary conditions and degenerate input ---------------------------------------------------

TEST(LodBoundaries, MinimumPixelsGivesLowestLevel) {
  SvoObject obj = test::toObject(test::sphereShell(32), "sphere32");
  CpuRenderer r;
  for (LodPolicy pol : {LodPolicy::Distance, LodPolicy::FillApprox, LodPolicy::FillAccurate, LodPolicy::ScreenError}) {
    LodParams p;
    p.policy = pol;
    p.distance.spacing = 1000.0;  // Eq. 2 alone would give almost the finest level far away
    LodController c(obj, p, &r);
    double lambda = -1.0;
    LodStats st;
    // A couple of thousand units away the bounds cover less than one pixel centre.
    ASSERT_EQ(c.evaluate(atDistance(obj, 3000.0, {0.2, 0.1, 1.0}), nullptr, &lambda, &st).message, "");
    EXPECT_EQ(lambda, 0.0) << lodPolicyName(pol);
    EXPECT_TRUE(st.flags & kLodBelowMinPixels);
    EXPECT_LE(st.object_pixels, 1u);
    EXPECT_EQ(st.passes, 0u);  // no evaluation
    // Behind the camera: no pixel at all.
    Camera away = atDistance(obj, 5.0, {0.0, 0.0, 1.0});
    away.target = away.eye + glm::dvec3(0.0, 0.0, 1.0);
    EXPECT_EQ(c.objectPixels(away), 0u);
    ASSERT_EQ(c.evaluate(away, nullptr, &lambda, &st).message, "");
    EXPECT_EQ(lambda, 0.0);
    // Back in view: calibrated again, not crawling up from 0.
    ASSERT_EQ(c.evaluate(atDistance(obj, 6.0, {0.2, 0.1, 1.0}), nullptr, &lambda, &st).message, "");
    EXPECT_TRUE(st.flags & kLodCalibrated);
    EXPECT_GT(lambda, 1.0) << lodPolicyName(pol);
  }
}

// 5.3 maximum: once the previous frame drew as many voxels as it covered pixels, lambda does
// not rise into a finer drawn level than that frame's (it may still rise inside its own).
TEST(LodBoundaries, VoxelsPerPixelCapStopsRising) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  LodParams p;
  p.policy = LodPolicy::ScreenError;
  p.pixel_target = 0.125;  // asks for far more detail than one voxel per pixel
  p.hysteresis_up = p.hysteresis_down = 0.0;
  LodController c(obj, p, &r);
  std::vector<Camera> path;
  for (int k = 0; k < 20; ++k) path.push_back(atDistance(obj, 240.0 * std::pow(0.95, k), {0.3, 0.4, 1.0}));
  const PathRun run = runPath(obj, r, c, path, true);
  int held = 0;
  for (std::size_t i = 1; i < path.size(); ++i) {
    const FrameStats& prev = run.frames[i - 1].stats;
    const double target = c.screenErrorLambda(path[i]);
    if (prev.voxels_drawn >= prev.pixels_covered) {
      // Not a finer drawn level than the previous frame's: lambda below it (the transition
      // at lambda in [D-1, D) draws level D's boxes).
      EXPECT_LT(run.lambda[i], static_cast<double>(prev.drawn_level)) << i;
      EXPECT_GE(run.lambda[i], run.lambda[i - 1]) << i;  // but it may still rise inside it
      if (target >= static_cast<double>(prev.drawn_level)) {
        ++held;
        EXPECT_TRUE(run.stats[i].flags & kLodVoxelCap) << i;
        EXPECT_LT(run.lambda[i], target) << i;
      }
    } else {
      EXPECT_FALSE(run.stats[i].flags & kLodVoxelCap) << i;
    }
  }
  EXPECT_GE(held, 5);
}

TEST(LodBoundaries, DegenerateInputFallsBack) {
  CpuRenderer r;
  // Fill-approx with the eye inside the bounds looking away from their centre: the
  // approximate node of the fine levels lies behind the eye; the coarse ones contain the eye
  // (saturated, not degenerate).
  {
    SvoObject obj = test::toObject(test::sphereShell(32), "sphere32");
    LodParams p;
    p.policy = LodPolicy::FillApprox;
    LodController c(obj, p, &r);
    Camera cam = defaultCamera(obj.bounds(), 160, 120, 60.0);
    cam.eye = glm::dvec3(obj.bounds().center()) + glm::dvec3(0.01, 0.0, 0.3);
    cam.target = cam.eye + glm::dvec3(0.0, 0.0, 1.0);
    double fill = 0.0;
    bool saturated = false;
    EXPECT_TRUE(c.approxFillRate(cam, 0, &fill, &saturated));
    EXPECT_TRUE(saturated);
    EXPECT_GE(fill, 160.0 * 120.0);
    EXPECT_FALSE(c.approxFillRate(cam, obj.finestLevel(), &fill));
    double lambda = -1.0;
    LodStats st;
    ASSERT_EQ(c.evaluate(cam, nullptr, &lambda, &st).message, "");
    EXPECT_TRUE(st.flags & kLodFallback);
    EXPECT_EQ(lambda, c.screenErrorLambda(cam));  // first frame: screen error
    // Held (not jumping) while the input stays degenerate, even as the camera turns.
    for (int k = 0; k < 5; ++k) {
      cam.target = cam.eye + glm::dvec3(0.1 * k, 0.0, 1.0);
      double next = -1.0;
      ASSERT_EQ(c.evaluate(cam, nullptr, &next, &st).message, "");
      EXPECT_TRUE(st.flags & kLodFallback);
      EXPECT_EQ(next, lambda);
    }
  }
  // Fill-accurate looking at an empty corner of the plate's bounds: pixels inside the bounds'
  // projection, none on a node.
  {
    SvoObject obj = test::toObject(test::tiltedPlate(64), "plate64");
    const Bounds b = obj.bounds();
    LodParams p;
    p.policy = LodPolicy::FillAccurate;
    LodController c(obj, p, &r);
    Camera cam;
    cam.width = 64;
    cam.height = 48;
    cam.fov_deg = 2.0;
    cam.target = glm::dvec3(b.max.x - 0.02, b.max.y - 0.02, b.center().z);
    cam.eye = cam.target + glm::dvec3(0.0, 0.0, 3.0);
    ASSERT_GT(c.objectPixels(cam), 100u);
    DepthIdBuffer buf;
    ASSERT_EQ(c.depthIdPass(cam, obj.finestLevel(), &buf).message, "");
    EXPECT_FALSE(minDepthAtomic(buf).found);
    double lambda = -1.0;
    LodStats st;
    ASSERT_EQ(c.evaluate(cam, nullptr, &lambda, &st).message, "");
    EXPECT_TRUE(st.flags & kLodFallback);
    EXPECT_EQ(lambda, c.screenErrorLambda(cam));
  }
}

// ---- Stability ----------------------------------------------------------------------------------

// Static camera: after calibration lambda stays constant over 30 frames, every policy.
TEST(LodStability, StaticCamera) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  for (const Config& cfg : allConfigs()) {
    for (double dist : {5.0, 12.0, 30.0}) {
      LodController c(obj, cfg.params, &r);
      ASSERT_EQ(c.error(), "");
      const std::vector<Camera> path(31, atDistance(obj, dist, {0.3, 0.4, 1.0}));
      const PathRun run = runPath(obj, r, c, path, true);
      ASSERT_TRUE(run.stats[0].flags & kLodCalibrated);
      for (std::size_t i = 1; i < path.size(); ++i)
        EXPECT_NEAR(run.lambda[i], run.lambda[0], 1e-6) << cfg.name << " d=" << dist << " frame " << i;
    }
  }
}

// Slow dolly from far to near: lambda never decreases, every policy, and it moves without
// jumps: the geometric policies by at most twice the dolly's own rate (log2 of the distance
// falls 0.066 levels a frame), every policy by at most the slew limit (0.25 levels a frame).
// Without the slew limit the fill policies' level changes and Eq. 2's linear form jump further.
TEST(LodStability, DollyInIsMonotone) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  std::vector<Camera> path;
  for (int k = 0; k < 70; ++k) path.push_back(atDistance(obj, 50.0 * std::pow(0.955, k), {0.3, 0.4, 1.0}));
  const double rate = -std::log2(0.955);
  auto maxStepOf = [](const PathRun& run) {
    double m = 0.0;
    for (std::size_t i = 1; i < run.lambda.size(); ++i) m = std::max(m, run.lambda[i] - run.lambda[i - 1]);
    return m;
  };
  for (const Config& cfg : allConfigs(false)) {
    LodController c(obj, cfg.params, &r);
    const PathRun run = runPath(obj, r, c, path, true);
    for (std::size_t i = 1; i < path.size(); ++i)
      EXPECT_GE(run.lambda[i], run.lambda[i - 1]) << cfg.name << " frame " << i;
    const double maxStep = maxStepOf(run);
    std::printf("  dolly %-22s max lambda step %.3f\n", cfg.name.c_str(), maxStep);
    EXPECT_LE(maxStep, cfg.params.max_lambda_step + 1e-9) << cfg.name;
    if (cfg.name == "distance-log2" || cfg.name == "screen-error") {
      EXPECT_LE(maxStep, 2.0 * rate) << cfg.name;
    }
    // The paper's node estimator counts at least 1 px for any visible node, so with
    // min_rate = 1 calibration starts at the finest level and there is nowhere to rise
    // (LodCalibration.PaperNodeEstimatorStartsAtFinest).
    if (cfg.name != "fill-accurate-paper") {
      EXPECT_GT(run.lambda.back(), run.lambda.front() + 2.0) << cfg.name;
    }
  }
  for (const Config& cfg : allConfigs(false)) {
    if (cfg.name != "distance" && cfg.name != "fill-accurate") continue;
    LodParams p = cfg.params;
    p.max_lambda_step = 0.0;
    LodController c(obj, p, &r);
    const double maxStep = maxStepOf(runPath(obj, r, c, path, true));
    std::printf("  dolly %-22s without the slew limit: max lambda step %.3f\n", cfg.name.c_str(), maxStep);
    EXPECT_GT(maxStep, 0.25) << cfg.name;  // measured 0.258 (distance), 0.415 (fill-accurate)
  }
}

// Orbit whose distance oscillates by one level (a factor 2 either way): lambda reverses no
// more often than the distance, and no level is entered and left within fewer than
// min_frames_per_level frames.
TEST(LodStability, OrbitNoOscillation) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  std::vector<Camera> path;
  std::vector<double> dist;
  const int frames = 80, period = 40;
  for (int k = 0; k < frames; ++k) {
    const double a = 2.0 * 3.14159265358979323846 * k / period;
    const double d = 12.0 * std::pow(2.0, std::sin(a));
    const double az = 0.07 * k;
    dist.push_back(d);
    path.push_back(atDistance(obj, d, {std::sin(az), 0.35, std::cos(az)}));
  }
  const int distReversals = reversals(dist);
  ASSERT_EQ(distReversals, 4);
  for (const Config& cfg : allConfigs(false)) {
    LodController c(obj, cfg.params, &r);
    const PathRun run = runPath(obj, r, c, path, true);
    std::printf("orbit %-22s reversals %d (distance %d) shortest level run %d frames, lambda %.2f..%.2f\n",
                cfg.name.c_str(), reversals(run.lambda), distReversals,
                shortestInteriorLevelRun(run.lambda, obj.finestLevel()),
                *std::min_element(run.lambda.begin(), run.lambda.end()),
                *std::max_element(run.lambda.begin(), run.lambda.end()));
    EXPECT_LE(reversals(run.lambda), distReversals) << cfg.name;
    EXPECT_GE(shortestInteriorLevelRun(run.lambda, obj.finestLevel()),
              static_cast<int>(cfg.params.min_frames_per_level)) << cfg.name;
    // It does follow the distance: lambda spans more than one level (the paper's estimator
    // stays at the finest level, see LodCalibration.PaperNodeEstimatorStartsAtFinest).
    const auto mm = std::minmax_element(run.lambda.begin(), run.lambda.end());
    if (cfg.name != "fill-accurate-paper") {
      EXPECT_GT(*mm.second - *mm.first, 1.0) << cfg.name;
    }
  }
}

// With the dwell switched off, the same orbit with a fill policy that measures noisy integer
// pixel counts reverses more often: the anti-oscillation stage is what keeps it calm.
TEST(LodStability, HysteresisIsWhatPreventsFlicker) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  std::vector<Camera> path;
  std::vector<double> dist;
  for (int k = 0; k < 80; ++k) {
    const double a = 2.0 * 3.14159265358979323846 * k / 40.0;
    const double d = 12.0 * std::pow(2.0, std::sin(a));
    dist.push_back(d);
    path.push_back(atDistance(obj, d, {std::sin(0.07 * k), 0.35, std::cos(0.07 * k)}));
  }
  LodParams p;
  p.policy = LodPolicy::FillAccurate;
  p.hysteresis_up = p.hysteresis_down = 0.0;
  p.min_frames_per_level = 0;
  LodController raw(obj, p, &r);
  const PathRun run = runPath(obj, r, raw, path, true);
  std::printf("orbit fill-accurate without backlash and dwell: reversals %d (distance %d)\n", reversals(run.lambda),
              reversals(dist));
  EXPECT_GT(reversals(run.lambda), reversals(dist));
}

// ---- Parameters by name (command lines) ---------------------------------------------------------

TEST(LodParamsByName, SetsFieldsStrictly) {
  LodParams p;
  EXPECT_EQ(setLodParam(&p, "policy", "fill-accurate").message, "");
  EXPECT_EQ(p.policy, LodPolicy::FillAccurate);
  EXPECT_EQ(setLodParam(&p, "max-rate", "16").message, "");
  EXPECT_EQ(setLodParam(&p, "fill-x", "1").message, "");
  EXPECT_EQ(p.fill.max_rate, 16.0);
  EXPECT_EQ(p.fill.x, 1.0);
  EXPECT_EQ(setLodParam(&p, "reuse-frame", "").message, "");
  EXPECT_TRUE(p.reuse_previous_frame);
  EXPECT_FALSE(lodParamTakesValue("reuse-frame"));
  EXPECT_TRUE(lodParamTakesValue("dwell"));
  EXPECT_EQ(setLodParam(&p, "min-search", "reduction").message, "");
  EXPECT_TRUE(p.use_reduction);
  EXPECT_EQ(setLodParam(&p, "dwell", "0").message, "");
  EXPECT_EQ(p.min_frames_per_level, 0u);
  EXPECT_EQ(setLodParam(&p, "distance-form", "log2").message, "");
  EXPECT_EQ(p.distance.form, DistanceForm::Log2);
  EXPECT_EQ(p.fill.weight, FillWeight::Log);  // the default
  EXPECT_EQ(setLodParam(&p, "fill-weight", "linear").message, "");
  EXPECT_EQ(p.fill.weight, FillWeight::Linear);
  EXPECT_EQ(setLodParam(&p, "max-step", "0.5").message, "");
  EXPECT_EQ(p.max_lambda_step, 0.5);
  EXPECT_EQ(setLodParam(&p, "approx-samples", "1").message, "");
  EXPECT_EQ(p.approx_samples, 1u);
  // Strict: trailing garbage, out of range, non-integers for counts, unknown choices and names.
  const LodParams before = p;
  EXPECT_NE(setLodParam(&p, "max-rate", "16px").message, "");
  EXPECT_NE(setLodParam(&p, "pixel-target", "0").message, "");
  EXPECT_NE(setLodParam(&p, "pixel-target", "nan").message, "");
  EXPECT_NE(setLodParam(&p, "dwell", "2.5").message, "");
  EXPECT_NE(setLodParam(&p, "hysteresis-up", "1.5").message, "");
  EXPECT_NE(setLodParam(&p, "policy", "fill").message, "");
  EXPECT_NE(setLodParam(&p, "estimator", "median").message, "");
  EXPECT_NE(setLodParam(&p, "fill-weight", "sqrt").message, "");
  EXPECT_NE(setLodParam(&p, "max-step", "-0.1").message, "");
  EXPECT_NE(setLodParam(&p, "approx-samples", "0").message, "");
  EXPECT_NE(setLodParam(&p, "approx-samples", "17").message, "");
  EXPECT_NE(setLodParam(&p, "approx-samples", "2.5").message, "");
  EXPECT_NE(setLodParam(&p, "no-such", "1").message.find("--no-such"), std::string::npos);
  EXPECT_EQ(p.fill.max_rate, before.fill.max_rate);
  EXPECT_EQ(p.pixel_target, before.pixel_target);
  EXPECT_EQ(p.policy, before.policy);
  EXPECT_EQ(p.fill.weight, before.fill.weight);
  EXPECT_EQ(p.max_lambda_step, before.max_lambda_step);
  EXPECT_EQ(p.approx_samples, before.approx_samples);
  EXPECT_FALSE(isLodParam("no-such"));
  // Help lists every parameter.
  const std::string help = lodParamHelp();
  for (const char* n : {"--policy", "--pixel-target", "--max-rate", "--min-rate", "--fill-x", "--reuse-frame",
                        "--min-search", "--dwell", "--fallback", "--fill-weight", "--max-step", "--approx-samples"})
    EXPECT_NE(help.find(n), std::string::npos) << n;
}

// Same lambdas, pattern nodes and fill rates for one thread and for all threads.
TEST(LodDeterminism, IndependentOfThreadCount) {
  SvoObject obj = test::toObject(test::sphereShell(64), "sphere64");
  CpuRenderer r;
  std::vector<Camera> path;
  for (int k = 0; k < 16; ++k) path.push_back(atDistance(obj, 30.0 * std::pow(0.85, k), {0.3, 0.4 + 0.03 * k, 1.0}));
  for (const Config& cfg : allConfigs()) {
    LodParams one = cfg.params, all = cfg.params;
    one.max_threads = 1;
    all.max_threads = 0;
    LodController c1(obj, one, &r), c0(obj, all, &r);
    const PathRun a = runPath(obj, r, c1, path, true), b = runPath(obj, r, c0, path, true);
    ASSERT_EQ(a.lambda.size(), b.lambda.size());
    for (std::size_t i = 0; i < a.lambda.size(); ++i) {
      EXPECT_EQ(a.lambda[i], b.lambda[i]) << cfg.name << " " << i;
      EXPECT_EQ(a.stats[i].pattern_node, b.stats[i].pattern_node) << cfg.name << " " << i;
      EXPECT_EQ(a.stats[i].fill_rate, b.stats[i].fill_rate) << cfg.name << " " << i;
    }
  }
}
