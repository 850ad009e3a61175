// Transition::CrossFade (the image-blend baseline): its end points are the discrete levels,
// it is the pixel-wise blend in between, and a lambda sweep across one level changes the image
// evenly (continuity ratio near 1, MEASURE.md).
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cmath>

using namespace svo;
using namespace svo::runtime;

namespace {

Frame renderAt(const SvoObject& obj, const Camera& cam, double lambda, Transition t) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  o.rounding = Rounding::Nearest;  // discrete sweeps switch half-way; cross-fade ignores it
  o.background[0] = 10;
  o.background[1] = 20;
  o.background[2] = 30;
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}

const SvoObject& sphere() {
  static const SvoObject o = test::toObject(test::sphereShell(64), "sphere");
  return o;
}

Camera view() {
  Camera c = defaultCamera(sphere().bounds(), 96, 72, 40.0);
  const double d = glm::length(c.eye - c.target);
  c.eye = c.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * d;
  return c;
}

}  // namespace

TEST(CrossFade, Names) {
  Transition t = Transition::Paper;
  ASSERT_TRUE(parseTransition("cross-fade", &t));
  EXPECT_EQ(t, Transition::CrossFade);
  EXPECT_STREQ(transitionName(Transition::CrossFade), "cross-fade");
}

// w = 0 is discrete level L, byte for byte (colour, coverage, ids, depth).
TEST(CrossFade, WeightZeroIsDiscreteLevel) {
  const Camera cam = view();
  for (double L : {2.0, 3.0, 4.0}) {
    const Frame c = renderAt(sphere(), cam, L, Transition::CrossFade);
    const Frame d = renderAt(sphere(), cam, L, Transition::Discrete);
    EXPECT_EQ(c.color, d.color) << L;
    EXPECT_EQ(c.coverage, d.coverage) << L;
    EXPECT_EQ(c.ids, d.ids) << L;
    EXPECT_EQ(c.depth, d.depth) << L;
  }
}

// w -> 1: the colours and ids are level L+1's (the blend weight of L is under half a step for
// every 8-bit difference); coverage is the union, so it is L+1's plus L's pixels, which show
// the background colour.
TEST(CrossFade, WeightNearOneIsTheFinerLevel) {
  const Camera cam = view();
  const Frame c = renderAt(sphere(), cam, 3.999, Transition::CrossFade);
  const Frame lo = renderAt(sphere(), cam, 3.0, Transition::Discrete);
  const Frame hi = renderAt(sphere(), cam, 4.0, Transition::Discrete);
  EXPECT_EQ(c.color, hi.color);
  std::uint64_t onlyLo = 0;
  for (std::size_t p = 0; p < c.coverage.size(); ++p) {
    EXPECT_EQ(c.coverage[p], (lo.coverage[p] || hi.coverage[p]) ? 1 : 0);
    if (hi.coverage[p]) {
      EXPECT_EQ(c.ids[p], hi.ids[p]);
      EXPECT_EQ(c.depth[p], std::min(lo.depth[p], hi.depth[p]));
    }
    if (lo.coverage[p] && !hi.coverage[p]) ++onlyLo;
  }
  EXPECT_GT(onlyLo, 0u);  // the coarse silhouette is larger: the union case is exercised
  EXPECT_EQ(c.stats.voxels_drawn, lo.stats.voxels_drawn + hi.stats.voxels_drawn);
  EXPECT_EQ(c.stats.rays, 2 * lo.stats.rays);
}

// Midway every colour is the rounded mean of the two levels' (background where uncovered).
TEST(CrossFade, MidwayIsThePixelBlend) {
  const Camera cam = view();
  const Frame c = renderAt(sphere(), cam, 3.25, Transition::CrossFade);
  const Frame lo = renderAt(sphere(), cam, 3.0, Transition::Discrete);
  const Frame hi = renderAt(sphere(), cam, 4.0, Transition::Discrete);
  for (std::size_t i = 0; i < c.color.size(); ++i)
    ASSERT_EQ(c.color[i], static_cast<std::uint8_t>(std::lround(0.75f * lo.color[i] + 0.25f * hi.color[i]))) << i;
  for (std::size_t p = 0; p < c.ids.size(); ++p) {
    if (lo.coverage[p]) {
      ASSERT_EQ(c.ids[p], lo.ids[p]) << p;  // level L dominates below w = 0.5
    }
  }
}

// A 16-step sweep across one level: discrete pops (C = 16 from one step), the cross-fade
// spreads the change evenly (MEASURE.md saw 1.10 on its test scene; 8-bit rounding keeps it
// a little above 1).
TEST(CrossFade, SweepIsContinuous) {
  const Camera cam = view();
  auto sweepC = [&](Transition t) {
    std::vector<double> steps;
    Frame prev = renderAt(sphere(), cam, 3.0, t);
    for (int k = 1; k <= 16; ++k) {
      const double lambda = k == 16 ? 3.999 : 3.0 + k / 16.0;
      Frame cur = renderAt(sphere(), cam, lambda, t);
      steps.push_back(meanAbsDiff(prev, cur));
      prev = std::move(cur);
    }
    return continuityRatio(steps);
  };
  const double cf = sweepC(Transition::CrossFade);
  EXPECT_LT(cf, 1.3);
  EXPECT_GE(cf, 1.0);
  EXPECT_GT(sweepC(Transition::Discrete), 10.0);
}
