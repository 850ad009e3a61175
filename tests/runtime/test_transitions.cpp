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

Frame renderAt(const SvoObject& obj, const Camera& cam, double lambda, Transition t) {
  CpuRenderer r;
  RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  Frame f;
  const std::string e = r.render(obj, cam, o, &f);
  EXPECT_EQ(e, "");
  return f;
}

Camera viewOf(const SvoObject& obj, std::uint32_t w, std::uint32_t h, glm::dvec3 dir) {
  Camera c = defaultCamera(obj.bounds(), w, h, 40.0);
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
  std::uint64_t maxHoles = 0, maxFragments = 0, endHoles = 0, endFragments = 0;
};
// 17 frames lambda = L + k/16, k = 0..16 (the last is level L+1 itself).
Sweep sweep(const SvoObject& obj, const Camera& cam, std::uint32_t L, Transition t) {
  Sweep s;
  std::vector<double> steps;
  Frame prev;
  for (int k = 0; k <= 16; ++k) {
    Frame cur = renderAt(obj, cam, L + k / 16.0, t);
    const CoverageTopology topo = coverageTopology(cur.coverage, cur.width, cur.height);
    if (k == 0 || k == 16) {
      s.endHoles = std::max(s.endHoles, topo.holes);
      s.endFragments = std::max(s.endFragments, topo.fragments);
    } else {
      s.maxHoles = std::max(s.maxHoles, topo.holes);
      s.maxFragments = std::max(s.maxFragments, topo.fragments);
    }
    if (k > 0) steps.push_back(meanAbsDiff(prev, cur));
    prev = std::move(cur);
  }
  s.C = continuityRatio(steps);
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

// Holes and detached fragments: the sphere shell (one voxel thick, so redundant nodes sit on
// both sides of a thin surface). Paper creates none that neither end point has; center
// (shrinking about the centre, which the paper rejects) detaches fragments and opens holes.
TEST(Transitions, PaperOpensNoHolesCenterDoes) {
  Shape& s = shapes()[0];
  const Camera cam = viewOf(s.obj, 160, 120, kViews[0]);
  std::uint64_t centerNew = 0;
  for (std::uint32_t L : {4u, 5u}) {
    const Sweep paper = sweep(s.obj, cam, L, Transition::Paper);
    const Sweep center = sweep(s.obj, cam, L, Transition::Center);
    std::printf("sphere L=%u: paper holes %llu frags %llu, center holes %llu frags %llu (ends %llu %llu)\n", L,
                static_cast<unsigned long long>(paper.maxHoles), static_cast<unsigned long long>(paper.maxFragments),
                static_cast<unsigned long long>(center.maxHoles), static_cast<unsigned long long>(center.maxFragments),
                static_cast<unsigned long long>(paper.endHoles), static_cast<unsigned long long>(paper.endFragments));
    EXPECT_LE(paper.maxHoles, paper.endHoles) << "L=" << L;
    EXPECT_LE(paper.maxFragments, paper.endFragments) << "L=" << L;
    centerNew += (center.maxHoles > center.endHoles ? center.maxHoles - center.endHoles : 0) +
                 (center.maxFragments > center.endFragments ? center.maxFragments - center.endFragments : 0);
  }
  EXPECT_GE(centerNew, 4u);
}
