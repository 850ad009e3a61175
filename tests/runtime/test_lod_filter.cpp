// The temporal filter on its own (LodFilter, runtime/include/svo/runtime/lod.h): the slew bound,
// the backlash, the dwell, a constant input, parameters changed mid-run, and the same lambdas as
// a LodController whose distance policy produces the targets.
#include "test_lod_util.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using namespace svo::lodtest;

namespace {
LodFilterParams filterParams(double up, double down, double step, std::uint32_t dwell) {
  LodFilterParams p;
  p.hysteresis_up = up;
  p.hysteresis_down = down;
  p.max_lambda_step = step;
  p.min_frames_per_level = dwell;
  return p;
}
}  // namespace

TEST(LodFilter, FirstStepTakesTargetAndConstantInputStaysConstant) {
  LodFilter f(6, LodFilterParams{});
  EXPECT_FALSE(f.started());
  EXPECT_EQ(f.step(3.3), 3.3);  // no slew from the initial 0: nothing was drawn before
  EXPECT_TRUE(f.started());
  for (int i = 0; i < 20; ++i) EXPECT_EQ(f.step(3.3), 3.3);
  // Clamped to [0, finest].
  LodFilter g(4, filterParams(0, 0, 0, 0));
  EXPECT_EQ(g.step(7.0), 4.0);
  EXPECT_EQ(g.step(-1.0), 0.0);
}

TEST(LodFilter, SlewBoundsEveryStep) {
  LodFilter f(8, filterParams(0.0, 0.0, 0.25, 0));
  f.step(0.0);
  std::vector<double> out;
  for (int i = 0; i < 30; ++i) out.push_back(f.step(7.0));
  double prev = 0.0;
  for (double l : out) {
    EXPECT_LE(std::fabs(l - prev), 0.25 + 1e-12);
    prev = l;
  }
  EXPECT_EQ(out.back(), 7.0);
  EXPECT_NEAR(out[3], 1.0, 1e-12);  // 4 steps of 0.25
  std::uint32_t flags = 0;
  f.step(0.0, {}, &flags);
  EXPECT_TRUE(flags & kLodSlewLimited);
  // A restart with slew is limited too; without it the target is taken at once.
  LodFilterInput r;
  r.restart = true;
  EXPECT_NEAR(f.step(3.0, r), 6.5, 1e-12);
  r.slew = false;
  EXPECT_EQ(f.step(3.0, r), 3.0);
}

TEST(LodFilter, BacklashNeedsUpPlusDownToReverse) {
  LodFilter f(8, filterParams(0.05, 0.15, 0.0, 0));
  EXPECT_EQ(f.step(2.0), 2.0);
  EXPECT_EQ(f.step(2.04), 2.0);           // within the play: held
  EXPECT_NEAR(f.step(2.2), 2.15, 1e-12);  // lags a rising target by `up`
  EXPECT_NEAR(f.step(2.1), 2.15, 1e-12);  // back by less than up + down: no reversal
  EXPECT_NEAR(f.step(1.9), 2.05, 1e-12);  // stays `down` above a falling target
  // The ends are taken as they are.
  EXPECT_EQ(f.step(8.0), 8.0);
  EXPECT_EQ(f.step(0.0), 0.0);
}

TEST(LodFilter, DwellHoldsANewLevelAtItsEdge) {
  LodFilter f(8, filterParams(0.0, 0.0, 0.0, 5));
  EXPECT_EQ(f.step(1.5), 1.5);
  EXPECT_EQ(f.step(2.5), 2.5);  // the first step's level may be left at once
  EXPECT_EQ(f.level(), 2u);
  for (int i = 0; i < 4; ++i) {  // level 2 entered 1..4 frames ago: held at its lower edge
    std::uint32_t flags = 0;
    EXPECT_EQ(f.step(1.5, {}, &flags), 2.0) << i;
    EXPECT_TRUE(flags & kLodDwellHeld);
  }
  EXPECT_EQ(f.step(1.5), 1.5);  // 5 frames: released
  // Frames skipped without a step count: 3 frames later plus 2 more reach the dwell.
  LodFilterInput skip;
  skip.frames = 3;
  EXPECT_EQ(f.step(1.5, skip), 1.5);
  EXPECT_EQ(f.step(2.5), 2.0 - 1e-6);  // level 1 entered 4 frames ago: held just below level 2
  EXPECT_EQ(f.step(2.5), 2.5);
}

TEST(LodFilter, ParamsChangeKeepsTheState) {
  LodFilter f(8, filterParams(0.0, 0.0, 0.25, 0));
  f.step(4.0);
  f.setParams(filterParams(0.0, 0.0, 0.1, 0));
  EXPECT_TRUE(f.started());
  EXPECT_NEAR(f.step(0.0), 3.9, 1e-12);  // ramps from the kept lambda under the new limit
  f.reset();
  EXPECT_FALSE(f.started());
  EXPECT_EQ(f.lambda(), 0.0);
  EXPECT_EQ(f.step(5.0), 5.0);
}

// A controller with the distance policy is its target (Eq. 2, clamped) through this filter.
TEST(LodFilter, SameLambdasAsDistanceController) {
  SvoObject obj = test::toObject(test::sphereShell(32), "sphere32");
  LodParams p;
  p.policy = LodPolicy::Distance;
  LodController c(obj, p);
  ASSERT_EQ(c.error(), "");
  LodFilter f(obj.finestLevel(), LodFilterParams::of(p));
  const double S = obj.cellSize(0);
  int moved = 0;
  double last = -1.0;
  for (int i = 0; i < 80; ++i) {
    // Dolly in and out with a step that jumps at frame 40 (the slew and the dwell act).
    const double d = i < 40 ? S * (0.2 + 0.1 * i) : S * (0.5 + 0.05 * (i - 40));
    const Camera cam = atDistance(obj, d, glm::dvec3(0.3, 0.2, 1.0));
    double lambda = -1.0;
    ASSERT_EQ(c.evaluate(cam, nullptr, &lambda).message, "");
    const double expect = f.step(c.distanceLambda(cam), LodFilterInput{i == 0, true, 1});
    EXPECT_EQ(lambda, expect) << "frame " << i;
    if (lambda != last) ++moved;
    last = lambda;
  }
  EXPECT_GT(moved, 20);  // the sequence is not trivially constant
}
