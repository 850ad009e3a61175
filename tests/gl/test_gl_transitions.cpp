// The exactness and continuity properties of the rendering issue, for both GL pipelines:
// w = 0 equals the coarser level, w -> 1 converges to the finer one, a 16-step sweep spreads
// the change (paper) or pops (discrete), and paper opens no holes or fragments.
#include "gl_test_util.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::Pipeline;

namespace {

const glm::dvec3 kViews[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}};
constexpr std::uint32_t kW = 128, kH = 96;
const Pipeline kPipelines[] = {Pipeline::Compute, Pipeline::Raster};

struct Sweep {
  double C = 0;
  std::vector<double> steps;  // S_k, k = 1..16
  std::uint64_t maxHoles = 0, maxFragments = 0, endHoles = 0, endFragments = 0;
};
Sweep sweep(Renderer& r, const SvoObject& obj, const Camera& cam, std::uint32_t L, Transition t) {
  Sweep s;
  std::vector<double> steps;
  Frame prev;
  for (int k = 0; k <= 16; ++k) {
    Frame cur = test::renderWith(r, obj, cam, L + k / 16.0, t);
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
  s.steps = steps;
  return s;
}

}  // namespace

TEST(GlTransitions, WeightZeroMatchesCoarserLevel) {
  SVO_GL_OR_SKIP(gl);
  for (Pipeline p : kPipelines) {
    gl->setPipeline(p);
    for (test::GlShape& s : test::glShapes()) {
      for (const glm::dvec3& dir : kViews) {
        const Camera cam = test::viewOf(s.obj, kW, kH, dir);
        for (std::uint32_t L = 1; L < s.obj.finestLevel(); ++L) {
          const Frame d = test::renderWith(*gl, s.obj, cam, L, Transition::Discrete);
          for (Transition t : {Transition::Paper, Transition::Center}) {
            const Frame f = test::renderWith(*gl, s.obj, cam, L, t);
            const PixelDiff pd = comparePixels(d, f, 1);
            const std::string what = std::string(s.name) + " L=" + std::to_string(L) + " " + transitionName(t) +
                                     " " + gl->name();
            ASSERT_GT(pd.covered_union, 300u) << what;
            EXPECT_EQ(pd.pixels_over, 0u) << what;
            EXPECT_LE(static_cast<double>(pd.pixels_differ), 0.001 * static_cast<double>(pd.covered_union)) << what;
            EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.001 * static_cast<double>(pd.covered_union)) << what;
            EXPECT_EQ(f.stats.drawn_level, L + 1) << what;
          }
        }
      }
    }
  }
}

TEST(GlTransitions, WeightOneConvergesToFinerLevel) {
  SVO_GL_OR_SKIP(gl);
  for (Pipeline p : kPipelines) {
    gl->setPipeline(p);
    for (test::GlShape& s : test::glShapes()) {
      const Camera cam = test::viewOf(s.obj, kW, kH, kViews[0]);
      for (std::uint32_t L = 1; L < s.obj.finestLevel(); ++L) {
        const Frame d = test::renderWith(*gl, s.obj, cam, L + 1, Transition::Discrete);
        const Frame f = test::renderWith(*gl, s.obj, cam, L + 0.99999, Transition::Paper);
        const PixelDiff pd = comparePixels(d, f, 1);
        const std::string what = std::string(s.name) + " L=" + std::to_string(L) + " " + gl->name();
        EXPECT_LE(static_cast<double>(pd.pixels_over), 0.001 * static_cast<double>(pd.covered_union)) << what;
        EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.001 * static_cast<double>(pd.covered_union)) << what;
        const Frame mid = test::renderWith(*gl, s.obj, cam, L + 0.5, Transition::Paper);
        EXPECT_GT(meanAbsDiff(mid, d), 0.0) << what;
      }
    }
  }
}

// MEASURE.md's continuity ratio: paper C <= 1.5, discrete pops (C >= 8).
TEST(GlTransitions, SweepContinuity) {
  SVO_GL_OR_SKIP(gl);
  struct Case { std::size_t shape; std::uint32_t L; };
  const Case cases[] = {{0, 3}, {1, 3}, {2, 4}};
  for (Pipeline p : kPipelines) {
    gl->setPipeline(p);
    for (const Case& c : cases) {
      test::GlShape& s = test::glShapes()[c.shape];
      const Camera cam = test::viewOf(s.obj, kW, kH, kViews[0]);
      const Sweep paper = sweep(*gl, s.obj, cam, c.L, Transition::Paper);
      const Sweep discrete = sweep(*gl, s.obj, cam, c.L, Transition::Discrete);
      std::printf("%s %s L=%u: C paper %.3f, discrete %.3f\n", gl->name(), s.name, c.L, paper.C, discrete.C);
      EXPECT_LE(paper.C, 1.5) << s.name << " L=" << c.L << " " << gl->name();
      EXPECT_GT(paper.C, 1.0);
      EXPECT_GE(discrete.C, 8.0) << s.name << " L=" << c.L << " " << gl->name();
    }
  }
}

// The same with the voxel shape slabs (docs/GL.md "Voxel shape: slabs"): the sphere shell and
// the box at 32 with slabs fitted to their surfaces (test::addSlabs), both pipelines: C is the
// CPU tracer's (the same sweep on CpuRenderer), and within the cube sweeps' bound 1.5. (Before
// the redundant boxes were fitted to their parent's slab, cpu_trace.cpp fitToSlab, the box at
// L = 3 popped in both: C 3.32, the step from w = 10/16 to 11/16 three times the others.)
TEST(GlTransitions, SweepContinuityWithSlabs) {
  SVO_GL_OR_SKIP(gl);
  static const std::vector<SvoObject> shapes = [] {
    std::vector<SvoObject> v;
    format::Tree sphere = test::sphereShell(32);
    test::addSlabs(&sphere, test::Surface{[](const glm::dvec3& x) {
                                            const double l = glm::length(x);
                                            return l > 0 ? x * (0.8 / l) : glm::dvec3(0.8, 0, 0);
                                          },
                                          [](const glm::dvec3& x) { return glm::length(x) - 0.8; }});
    v.push_back(test::toObject(sphere, "sphere-slabs"));
    const glm::dvec3 h(0.55, 0.4, 0.3);  // test::solidBox's default half extents
    format::Tree box = test::solidBox(32);
    test::addSlabs(&box, test::Surface{[h](const glm::dvec3& x) {
                                         glm::dvec3 p = glm::clamp(x, -h, h);
                                         if (p != x) return p;
                                         int best = 0;
                                         for (int a = 1; a < 3; ++a)
                                           if (h[a] - std::fabs(x[a]) < h[best] - std::fabs(x[best])) best = a;
                                         p[best] = x[best] < 0 ? -h[best] : h[best];
                                         return p;
                                       },
                                       [h](const glm::dvec3& x) {
                                         const glm::dvec3 q = glm::abs(x) - h;
                                         return std::max(q.x, std::max(q.y, q.z));
                                       }});
    v.push_back(test::toObject(box, "box-slabs"));
    return v;
  }();
  CpuRenderer cpu;
  for (Pipeline p : kPipelines) {
    gl->setPipeline(p);
    for (const SvoObject& obj : shapes) {
      ASSERT_TRUE(obj.hasSlabs());
      const Camera cam = test::viewOf(obj, kW, kH, kViews[0]);
      for (std::uint32_t L : {3u, 4u}) {
        const Sweep paper = sweep(*gl, obj, cam, L, Transition::Paper);
        const Sweep discrete = sweep(*gl, obj, cam, L, Transition::Discrete);
        const Sweep cpuPaper = sweep(cpu, obj, cam, L, Transition::Paper);
        std::printf("%s %s L=%u: C paper %.3f (CPU %.3f), discrete %.3f; steps", gl->name(), obj.name().c_str(), L,
                    paper.C, cpuPaper.C, discrete.C);
        for (double v : paper.steps) std::printf(" %.4f", v);
        std::printf("\n");
        EXPECT_NEAR(paper.C, cpuPaper.C, 0.01) << obj.name() << " L=" << L << " " << gl->name();
        EXPECT_LE(paper.C, 1.5) << obj.name() << " L=" << L << " " << gl->name();
        EXPECT_GT(paper.C, 1.0);
        EXPECT_GE(discrete.C, 8.0) << obj.name() << " L=" << L << " " << gl->name();
      }
    }
  }
}

// Paper creates no holes or detached fragments that neither end point has; center does. The
// setting of the CPU renderer's test (tests/runtime): the resolution-64 sphere shell, one voxel
// thick, at 160x120, levels 4 and 5 (at resolution 32 the shell's coarse levels open holes
// between the end points in the CPU renderer too).
TEST(GlTransitions, PaperOpensNoHolesCenterDoes) {
  SVO_GL_OR_SKIP(gl);
  static const SvoObject sphere = test::toObject(test::sphereShell(64), "sphere64");
  const Camera cam = test::viewOf(sphere, 160, 120, kViews[0]);
  for (Pipeline p : kPipelines) {
    gl->setPipeline(p);
    std::uint64_t centerNew = 0;
    for (std::uint32_t L : {4u, 5u}) {
      const Sweep paper = sweep(*gl, sphere, cam, L, Transition::Paper);
      const Sweep center = sweep(*gl, sphere, cam, L, Transition::Center);
      std::printf("%s sphere64 L=%u: paper holes %llu frags %llu, center holes %llu frags %llu (ends %llu %llu)\n",
                  gl->name(), L, static_cast<unsigned long long>(paper.maxHoles),
                  static_cast<unsigned long long>(paper.maxFragments), static_cast<unsigned long long>(center.maxHoles),
                  static_cast<unsigned long long>(center.maxFragments), static_cast<unsigned long long>(paper.endHoles),
                  static_cast<unsigned long long>(paper.endFragments));
      EXPECT_LE(paper.maxHoles, paper.endHoles) << "L=" << L << " " << gl->name();
      EXPECT_LE(paper.maxFragments, paper.endFragments) << "L=" << L << " " << gl->name();
      centerNew += (center.maxHoles > center.endHoles ? center.maxHoles - center.endHoles : 0) +
                   (center.maxFragments > center.endFragments ? center.maxFragments - center.endFragments : 0);
    }
    EXPECT_GE(centerNew, 4u) << gl->name();
  }
}

// Every ShrinkShape draws the same redundant boxes in GL as in the CPU tracer (renderer.h), and
// the shapes differ from each other mid-transition (so a backend ignoring the option fails).
TEST(GlTransitions, ShrinkShapesMatchCpu) {
  SVO_GL_OR_SKIP(gl);
  CpuRenderer cpu;
  for (test::GlShape& s : test::glShapes()) {
    const Camera cam = test::viewOf(s.obj, kW, kH, kViews[1]);
    std::vector<Frame> refs;
    for (ShrinkShape shape : {ShrinkShape::Clustered, ShrinkShape::Uniform, ShrinkShape::AlongFade}) {
      RenderOptions o;
      o.lambda = 3.6;
      o.shape = shape;
      Frame ref;
      ASSERT_EQ(cpu.render(s.obj, cam, o, &ref).message, "");
      for (Pipeline p : kPipelines) {
        gl->setPipeline(p);
        Frame f;
        ASSERT_EQ(gl->render(s.obj, cam, o, &f).message, "");
        const std::string what = std::string(s.name) + " shape " + std::to_string(static_cast<int>(shape)) + " " + gl->name();
        EXPECT_GE(psnrSrgb(ref, f), 40.0) << what;
        EXPECT_LE(comparePixels(ref, f, 1).coverage_differ, kW * kH / 200) << what;
      }
      refs.push_back(std::move(ref));
    }
    EXPECT_GT(comparePixels(refs[0], refs[1], 0).coverage_differ, 0u) << s.name;
    EXPECT_GT(comparePixels(refs[0], refs[2], 0).coverage_differ, 0u) << s.name;
  }
}

// Transition::CrossFade through the GL backend (renderCrossFade over two GL renders): the
// blend of the GL backend's own discrete frames, continuous over a sweep, refused by draw().
TEST(GlTransitions, CrossFadeBlendsTheDiscreteLevels) {
  SVO_GL_OR_SKIP(gl);
  test::GlShape& s = test::glShapes()[0];
  const Camera cam = test::viewOf(s.obj, kW, kH, kViews[0]);
  for (Pipeline p : kPipelines) {
    gl->setPipeline(p);
    const Frame lo = test::renderWith(*gl, s.obj, cam, 3.0, Transition::Discrete);
    const Frame hi = test::renderWith(*gl, s.obj, cam, 4.0, Transition::Discrete);
    const Frame mid = test::renderWith(*gl, s.obj, cam, 3.25, Transition::CrossFade);
    ASSERT_EQ(mid.color.size(), lo.color.size());
    for (std::size_t i = 0; i < mid.color.size(); ++i)
      ASSERT_EQ(mid.color[i], static_cast<std::uint8_t>(std::lround(0.75f * lo.color[i] + 0.25f * hi.color[i])))
          << i << " " << gl->name();
    for (std::size_t q = 0; q < mid.coverage.size(); ++q)
      ASSERT_EQ(mid.coverage[q], (lo.coverage[q] || hi.coverage[q]) ? 1 : 0) << q << " " << gl->name();
    EXPECT_LE(sweep(*gl, s.obj, cam, 3, Transition::CrossFade).C, 1.3) << gl->name();
    RenderOptions o;
    o.lambda = 3.5;
    o.transition = Transition::CrossFade;
    FrameStats st;
    EXPECT_NE(gl->draw(s.obj, cam, o, &st).message, "") << gl->name();
  }
}
