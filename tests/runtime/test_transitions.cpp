// Exactness, convergence, continuity and topology of the fractional-LOD transitions, on
// analytic shapes voxelized in memory (shapes.h).
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

using namespace svo;
using namespace svo::runtime;

namespace {

Frame renderAt(const SvoObject& obj, const Camera& cam, double lambda, Transition t,
               ShrinkShape shape = RenderOptions{}.shape) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  o.shape = shape;
  Frame f;
  const std::string e = r.render(obj, cam, o, &f).message;
  EXPECT_EQ(e, "");
  return f;
}

// The view along `dir` at the bounding-sphere distance, looking at the bounds' centre: the setting
// the hole and fragment figures of docs/RUNTIME.md were measured in (frontCamera's target and
// distance; the three-quarter default frames closer and off-centre).
Camera viewOf(const SvoObject& obj, std::uint32_t w, std::uint32_t h, glm::dvec3 dir) {
  Camera c = frontCamera(obj.bounds(), w, h, 40.0);
  const double d = glm::length(c.eye - c.target);
  c.eye = c.target + glm::normalize(dir) * d;
  return c;
}

struct Shape {
  const char* name;
  SvoObject obj;
};

std::vector<Shape>& shapes() {
  static std::vector<Shape> s = [] {
    std::vector<Shape> v;
    v.push_back({"sphere", test::toObject(test::sphereShell(64), "sphere")});
    v.push_back({"box", test::toObject(test::solidBox(64), "box")});
    v.push_back({"plate", test::toObject(test::tiltedPlate(64), "plate")});
    return v;
  }();
  return s;
}

const glm::dvec3 kViews[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}};

}  // namespace

// At w = 0 paper and center draw level L+1 boxes that tile level L: the image must equal the
// discrete level L except grazing pixels (<= 0.1% of covered pixels, each within 1/255).
TEST(Transitions, WeightZeroMatchesCoarserLevel) {
  for (Shape& s : shapes()) {
    for (const glm::dvec3& dir : kViews) {
      const Camera cam = viewOf(s.obj, 160, 120, dir);
      for (std::uint32_t L = 1; L < s.obj.finestLevel(); ++L) {
        const Frame d = renderAt(s.obj, cam, L, Transition::Discrete);
        for (Transition t : {Transition::Paper, Transition::Center}) {
          const Frame f = renderAt(s.obj, cam, L, t);
          const PixelDiff pd = comparePixels(d, f, 1);
          ASSERT_GT(pd.covered_union, 1000u) << s.name;
          EXPECT_LE(pd.pixels_over, 0u) << s.name << " L=" << L << " " << transitionName(t);
          EXPECT_LE(static_cast<double>(pd.pixels_differ), 0.001 * static_cast<double>(pd.covered_union))
              << s.name << " L=" << L << " " << transitionName(t);
          EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.001 * static_cast<double>(pd.covered_union))
              << s.name << " L=" << L << " " << transitionName(t);
          EXPECT_EQ(f.stats.drawn_level, L + 1);
        }
      }
    }
  }
}

// As w -> 1 paper converges to the discrete level L+1 the same way.
TEST(Transitions, WeightOneConvergesToFinerLevel) {
  for (Shape& s : shapes()) {
    for (const glm::dvec3& dir : kViews) {
      const Camera cam = viewOf(s.obj, 160, 120, dir);
      for (std::uint32_t L = 1; L < s.obj.finestLevel(); ++L) {
        const Frame d = renderAt(s.obj, cam, L + 1, Transition::Discrete);
        const Frame f = renderAt(s.obj, cam, L + 0.99999, Transition::Paper);
        const PixelDiff pd = comparePixels(d, f, 1);
        EXPECT_LE(static_cast<double>(pd.pixels_over), 0.001 * static_cast<double>(pd.covered_union))
            << s.name << " L=" << L;
        EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.001 * static_cast<double>(pd.covered_union))
            << s.name << " L=" << L;
        // Half-way the image must differ from both ends (the transition does something).
        const Frame mid = renderAt(s.obj, cam, L + 0.5, Transition::Paper);
        EXPECT_GT(meanAbsDiff(mid, d), 0.0);
      }
    }
  }
}

namespace {
struct Sweep {
  double C = 0;
  std::uint64_t newHoles = 0, newFragments = 0;  // summed over the 15 inner frames
  std::uint64_t newHolePixels = 0, newFragmentPixels = 0, maxHolePixels = 0;
  std::size_t largestStep = 0;  // 0..15: which step of the sweep changed the image most
};
// 17 frames lambda = L + k/16, k = 0..16 (the last is level L+1 itself).
Sweep sweep(const SvoObject& obj, const Camera& cam, std::uint32_t L, Transition t,
            ShrinkShape shape = RenderOptions{}.shape) {
  Sweep s;
  std::vector<double> steps;
  std::vector<Frame> frames;
  for (int k = 0; k <= 16; ++k) {
    frames.push_back(renderAt(obj, cam, L + k / 16.0, t, shape));
    if (k > 0) steps.push_back(meanAbsDiff(frames[static_cast<std::size_t>(k) - 1], frames.back()));
  }
  for (std::size_t k = 1; k < 16; ++k) {
    const TopologyChange c = topologyChange(frames[k].coverage, frames[0].coverage, frames[16].coverage,
                                            frames[k].width, frames[k].height);
    s.newHoles += c.new_holes;
    s.newFragments += c.new_fragments;
    s.newHolePixels += c.new_hole_pixels;
    s.newFragmentPixels += c.new_fragment_pixels;
    s.maxHolePixels = std::max(s.maxHolePixels, c.new_hole_pixels);
  }
  s.C = continuityRatio(steps);
  s.largestStep = static_cast<std::size_t>(std::max_element(steps.begin(), steps.end()) - steps.begin());
  return s;
}
}  // namespace

// MEASURE.md's continuity ratio over a 16-step sweep: paper spreads the change (C <= 1.5),
// discrete pops (C = 16 for a single switch; asserted >= 8).
TEST(Transitions, SweepContinuity) {
  struct Case { std::size_t shape; std::uint32_t L; };
  const Case cases[] = {{0, 3}, {0, 4}, {1, 3}, {2, 4}};
  for (const Case& c : cases) {
    Shape& s = shapes()[c.shape];
    const Camera cam = viewOf(s.obj, 160, 120, kViews[0]);
    const Sweep paper = sweep(s.obj, cam, c.L, Transition::Paper);
    const Sweep discrete = sweep(s.obj, cam, c.L, Transition::Discrete);
    std::printf("%s L=%u: C paper %.3f, discrete %.3f\n", s.name, c.L, paper.C, discrete.C);
    EXPECT_LE(paper.C, 1.5) << s.name << " L=" << c.L;
    EXPECT_GT(paper.C, 1.0);
    EXPECT_GE(discrete.C, 8.0) << s.name << " L=" << c.L;
  }
}

// The other side of the hole trade-off (docs/RUNTIME.md, "Known limit of `paper`"): a redundant
// box that keeps its full cross-section across the fade direction (AlongFade) opens fewer gaps,
// but it covers what lies behind it with the parent's attributes until it vanishes at w = 1, so
// the sweep's largest step is its last one and C is far above the default's. Measured: sphere
// L3/L4 3.15 / 3.75, box L3 6.57, plate L4 3.93 (Clustered 1.17 / 1.14 / 1.23 / 1.16).
TEST(Transitions, FullCrossSectionPopsAtTheEnd) {
  struct Case { std::size_t shape; std::uint32_t L; };
  const Case cases[] = {{0, 3}, {0, 4}, {1, 3}, {2, 4}};
  for (const Case& c : cases) {
    Shape& s = shapes()[c.shape];
    const Camera cam = viewOf(s.obj, 160, 120, kViews[0]);
    const Sweep along = sweep(s.obj, cam, c.L, Transition::Paper, ShrinkShape::AlongFade);
    const Sweep clustered = sweep(s.obj, cam, c.L, Transition::Paper, ShrinkShape::Clustered);
    std::printf("%s L=%u: C along-fade %.3f, clustered %.3f\n", s.name, c.L, along.C, clustered.C);
    EXPECT_GE(along.C, 2.5) << s.name << " L=" << c.L;
    EXPECT_EQ(along.largestStep, 15u) << s.name << " L=" << c.L;
    EXPECT_GE(along.C, 2.0 * clustered.C) << s.name << " L=" << c.L;
  }
}

// Holes and detached fragments that neither end point has (image_metrics.h, topologyChange),
// summed over the 15 inner frames of each sweep. Paper detaches no fragment. With the default
// Clustered boxes the redundant boxes of a parent stay joined, so slits open only on parent
// cell boundaries; where such a slit on a silhouette is narrower than a pixel, point sampling
// breaks it into a few enclosed background pixels (docs/RUNTIME.md, "Known limit"). Measured
// (docs/RUNTIME.md): sphere L3/L4 2/0 new holes, plate 0/4, at most 2 pixels per frame;
// Uniform boxes (shrinking about the cell centre across the fade direction) 14/0 and 3/12.
// Center (shrinking about the centre, which the paper rejects) opens far more and detaches
// fragments on the thin sphere shell and at the plate's open edges.
TEST(Transitions, PaperDetachesNothingCenterDoes) {
  std::uint64_t paperNew = 0, uniformNew = 0, centerNew = 0, centerFragments = 0;
  for (std::size_t si : {0u, 2u}) {
    Shape& s = shapes()[si];
    const Camera cam = viewOf(s.obj, 160, 120, kViews[0]);
    for (std::uint32_t L : {3u, 4u}) {
      const Sweep paper = sweep(s.obj, cam, L, Transition::Paper);
      const Sweep uniform = sweep(s.obj, cam, L, Transition::Paper, ShrinkShape::Uniform);
      const Sweep center = sweep(s.obj, cam, L, Transition::Center);
      std::printf("%s L=%u: new holes/fragments (pixels) paper %llu/%llu (%llu/%llu, max %llu), uniform %llu/%llu, "
                  "center %llu/%llu (%llu/%llu)\n",
                  s.name, L, static_cast<unsigned long long>(paper.newHoles),
                  static_cast<unsigned long long>(paper.newFragments),
                  static_cast<unsigned long long>(paper.newHolePixels),
                  static_cast<unsigned long long>(paper.newFragmentPixels),
                  static_cast<unsigned long long>(paper.maxHolePixels),
                  static_cast<unsigned long long>(uniform.newHoles), static_cast<unsigned long long>(uniform.newFragments),
                  static_cast<unsigned long long>(center.newHoles), static_cast<unsigned long long>(center.newFragments),
                  static_cast<unsigned long long>(center.newHolePixels),
                  static_cast<unsigned long long>(center.newFragmentPixels));
      EXPECT_EQ(paper.newFragments, 0u) << s.name << " L=" << L;
      EXPECT_LE(paper.maxHolePixels, 2u) << s.name << " L=" << L;
      EXPECT_LE(paper.newHoles, 4u) << s.name << " L=" << L;
      paperNew += paper.newHoles + paper.newFragments;
      uniformNew += uniform.newHoles + uniform.newFragments;
      centerNew += center.newHoles + center.newFragments;
      centerFragments += center.newFragments;
    }
  }
  EXPECT_GE(centerFragments, 8u);
  EXPECT_LE(10 * paperNew, centerNew);
  // Clustered opens at most half the holes Uniform does on these sweeps (measured 6 against 29).
  EXPECT_LE(2 * paperNew, uniformNew);
}
