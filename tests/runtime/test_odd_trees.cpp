// The CPU renderer on trees that pass full validation but are odd (issue 8): a single voxel, a
// full grid, parents that each miss seven children (with every fade index 0..14), a resolution
// of 65536, and extreme voxel sizes, grid origins and bounds. Each is rendered with every
// transition at lambda 0, in between and finest, from outside, inside and oblique cameras; every
// frame must pass checkFrame (frame_checks.h), and the geometric facts below must hold exactly.
// The renderer fuzz target (tests/fuzz/fuzz_render_valid.cpp) explores the same space at random.
#include "../format/test_trees.h"
#include "frame_checks.h"
#include "shapes.h"
#include "svo/runtime/cpu_renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr std::uint32_t kW = 32, kH = 24;
const Transition kTransitions[] = {Transition::Paper, Transition::Center, Transition::Discrete};

// Places the tree's grid at `origin` with cells of `voxel` and bounds equal to the grid.
void place(format::Tree* t, float ox, float oy, float oz, float voxel) {
  t->voxel_size = voxel;
  const float o[3] = {ox, oy, oz};
  for (int a = 0; a < 3; ++a) {
    t->grid_origin[a] = o[a];
    t->bounds_min[a] = o[a];
    t->bounds_max[a] = o[a] + static_cast<float>(t->resolution) * voxel;
  }
}

format::Tree singleVoxel(std::uint32_t res, std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  format::Tree t = test::buildTree(res, {test::Leaf{x, y, z, {200, 60, 30}, format::encodeNormalOct16(0, 0, 1)}});
  place(&t, -1.0f, -1.0f, -1.0f, 2.0f / static_cast<float>(res));
  return t;
}

format::Tree fullGrid(std::uint32_t res) {
  std::vector<test::Leaf> leaves;
  for (std::uint32_t z = 0; z < res; ++z)
    for (std::uint32_t y = 0; y < res; ++y)
      for (std::uint32_t x = 0; x < res; ++x)
        leaves.push_back({x, y, z, {static_cast<std::uint8_t>(16 * x), static_cast<std::uint8_t>(16 * y), 90},
                          format::encodeNormalOct16(0.3f, 0.5f, 0.8f)});
  format::Tree t = test::buildTree(res, leaves);
  place(&t, -1.0f, -1.0f, -1.0f, 2.0f / static_cast<float>(res));
  return t;
}

// Leaves on every other cell along each axis: every parent of a leaf misses seven children.
// Fade indices cycle through all 15 values (7..13 point out of the parent, 14 is in place).
format::Tree lonelyParents(std::uint32_t res) {
  std::vector<test::Leaf> leaves;
  for (std::uint32_t z = 0; z < res; z += 2)
    for (std::uint32_t y = 0; y < res; y += 2)
      for (std::uint32_t x = 0; x < res; x += 2)
        leaves.push_back({x, y, z, {40, static_cast<std::uint8_t>(8 * x), 220}, format::encodeNormalOct16(0, 1, 0)});
  format::Tree t = test::buildTree(res, leaves);
  std::size_t k = 0;
  for (auto& level : t.levels)
    for (auto& f : level.fade) f = static_cast<std::uint8_t>(k++ % format::kDirectionsPerSlot);
  place(&t, -1.0f, -1.0f, -1.0f, 2.0f / static_cast<float>(res));
  return t;
}

std::vector<double> lambdas(const SvoObject& obj) {
  const double f = obj.finestLevel();
  std::vector<double> l = {0.0, f};
  if (f >= 1.0) {
    l.push_back(0.5);
    l.push_back(f - 0.5);
    l.push_back(f - 1.0);
    l.push_back(std::nextafter(f, 0.0));  // w just below 1
  }
  return l;
}

// Cameras: the default view of the grid, one inside the grid, an oblique corner view.
std::vector<Camera> cameras(const SvoObject& obj) {
  const Bounds g = obj.gridBounds();
  std::vector<Camera> c;
  c.push_back(defaultCamera(g, kW, kH));
  Camera inside;
  inside.width = kW;
  inside.height = kH;
  inside.eye = glm::dvec3(g.min) + glm::dvec3(g.extent()) * glm::dvec3(0.37, 0.52, 0.61);
  inside.target = glm::dvec3(g.min) + glm::dvec3(g.extent()) * glm::dvec3(0.9, 0.1, 0.2);
  c.push_back(inside);
  Camera corner = inside;
  corner.eye = glm::dvec3(g.max) + 0.8 * glm::dvec3(g.extent());
  corner.target = glm::dvec3(g.center());
  corner.fov_deg = 60.0;
  c.push_back(corner);
  return c;
}

struct Render {
  std::string error;
  Frame frame;
};

// Renders and checks the frame's consistency; the caller asserts the case's geometry.
Render render(const SvoObject& obj, const Camera& cam, Transition t, double lambda) {
  RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  o.max_threads = 1;
  o.background[1] = 7;
  Render r;
  CpuRenderer renderer;
  r.error = renderer.render(obj, cam, o, &r.frame).message;
  if (r.error.empty()) {
    const std::string bad = test::checkFrame(obj, cam, o, r.frame);
    EXPECT_EQ(bad, "") << transitionName(t) << " lambda " << lambda;
  }
  return r;
}

std::uint64_t covered(const Frame& f) { return f.stats.pixels_covered; }

// True when every pixel covered in `inner` is covered in `outer`.
bool coverageWithin(const Frame& inner, const Frame& outer) {
  for (std::size_t p = 0; p < inner.coverage.size(); ++p)
    if (inner.coverage[p] && !outer.coverage[p]) return false;
  return true;
}

// Every camera, transition and lambda renders and passes checkFrame.
void renderAll(const SvoObject& obj) {
  for (const Camera& cam : cameras(obj))
    for (Transition t : kTransitions)
      for (double l : lambdas(obj)) EXPECT_EQ(render(obj, cam, t, l).error, "") << transitionName(t) << " " << l;
}

}  // namespace

TEST(OddTrees, SingleVoxel) {
  const std::uint32_t res = 16;
  const SvoObject obj = test::toObject(singleVoxel(res, 5, 9, 3), "single");
  renderAll(obj);
  // A camera framing the voxel's own cell: at every level its ancestor is drawn, and a discrete
  // render at level L shows only node 0 of level L (each level has one node).
  const float v = 2.0f / res;
  const Bounds cell{glm::vec3(-1.0f) + v * glm::vec3(5, 9, 3), glm::vec3(-1.0f) + v * glm::vec3(6, 10, 4)};
  const Camera cam = defaultCamera(cell, kW, kH);
  std::uint64_t atFinest = 0;
  for (Transition t : kTransitions) {
    for (std::uint32_t L = 0; L <= obj.finestLevel(); ++L) {
      const Render r = render(obj, cam, t, L);
      ASSERT_EQ(r.error, "");
      EXPECT_GT(covered(r.frame), 0u) << transitionName(t) << " level " << L;
      for (std::size_t p = 0; p < r.frame.ids.size(); ++p) {
        if (!r.frame.coverage[p]) continue;
        // Discrete and the finest level draw node L:0; a transition at w = 0 draws level L+1,
        // the real child L+1:0 or a redundant slot carrying its parent's id L:0.
        const std::uint32_t id = r.frame.ids[p];
        const bool drawsNext = t != Transition::Discrete && L < obj.finestLevel();
        ASSERT_TRUE(id == obj.nodeIds().id(L, 0) || (drawsNext && id == obj.nodeIds().id(L + 1, 0)))
            << transitionName(t) << " level " << L << " id " << id;
      }
      if (L == obj.finestLevel()) {
        if (atFinest == 0) atFinest = covered(r.frame);
        EXPECT_EQ(covered(r.frame), atFinest) << "every transition draws the finest level alike";
      }
    }
    // The framing camera sits inside the root cell: at lambda 0 it sees the root everywhere,
    // at depth 0.
    const Render root = render(obj, cam, t, 0.0);
    EXPECT_EQ(covered(root.frame), std::uint64_t{kW} * kH);
    for (float d : root.frame.depth) EXPECT_EQ(d, 0.0f);
  }
}

TEST(OddTrees, FullGrid) {
  const SvoObject obj = test::toObject(fullGrid(8), "full");
  renderAll(obj);
  const std::vector<Camera> cams = cameras(obj);
  // No redundant nodes: every level tiles the same cube, so coverage is the same at every
  // lambda and transition, and a camera inside the grid sees a node at depth 0 in every pixel.
  const Render ref = render(obj, cams[0], Transition::Discrete, 0.0);
  ASSERT_GT(covered(ref.frame), 0u);
  for (Transition t : kTransitions)
    for (double l : lambdas(obj)) {
      const Render r = render(obj, cams[0], t, l);
      EXPECT_EQ(r.frame.coverage, ref.frame.coverage) << transitionName(t) << " lambda " << l;
      const Render in = render(obj, cams[1], t, l);
      EXPECT_EQ(covered(in.frame), std::uint64_t{kW} * kH) << transitionName(t) << " lambda " << l;
      for (float d : in.frame.depth) ASSERT_EQ(d, 0.0f);
    }
}

TEST(OddTrees, ParentsMissingSevenChildren) {
  const std::uint32_t res = 16;
  const SvoObject obj = test::toObject(lonelyParents(res), "lonely");
  const std::uint32_t f = obj.finestLevel();
  ASSERT_EQ(obj.level(f).node_count, obj.level(f - 1).node_count);  // one child per parent
  ASSERT_EQ(obj.level(f - 1).redundant_count, 7 * obj.level(f - 1).node_count);
  renderAll(obj);
  // Each leaf lies in its parent's cell and a redundant box in its slot's cell, so what the
  // transition between f-1 and f covers lies within level f-1's coverage and contains level f's.
  for (const Camera& cam : cameras(obj)) {
    const Render parents = render(obj, cam, Transition::Discrete, f - 1);
    const Render leaves = render(obj, cam, Transition::Discrete, f);
    EXPECT_TRUE(coverageWithin(leaves.frame, parents.frame));
    for (Transition t : {Transition::Paper, Transition::Center})
      for (double l : {f - 0.75, f - 0.5, f - 0.25}) {
        const Render mid = render(obj, cam, t, l);
        EXPECT_TRUE(coverageWithin(mid.frame, parents.frame)) << transitionName(t) << " " << l;
        EXPECT_TRUE(coverageWithin(leaves.frame, mid.frame)) << transitionName(t) << " " << l;
      }
  }
}

TEST(OddTrees, DeepestResolution) {
  // 17 levels, one voxel at the far corner of a 65536^3 grid.
  const SvoObject obj = test::toObject(singleVoxel(65536, 65535, 0, 65535), "deep");
  ASSERT_EQ(obj.levelCount(), 17u);
  renderAll(obj);
  const float v = 2.0f / 65536.0f;
  const Bounds cell{glm::vec3(-1.0f + 65535 * v, -1.0f, -1.0f + 65535 * v), glm::vec3(1.0f, -1.0f + v, 1.0f)};
  for (Transition t : kTransitions) {
    const Render r = render(obj, defaultCamera(cell, kW, kH), t, obj.finestLevel());
    ASSERT_EQ(r.error, "");
    EXPECT_GT(covered(r.frame), 0u);
  }
}

TEST(OddTrees, ExtremeBounds) {
  struct Geometry {
    const char* what;
    float origin, voxel;
    float bmin, bmax;  // per axis; NAN: the grid's extent
  };
  const Geometry geometries[] = {
      {"huge cells", -1e30f, 1e29f, NAN, NAN},
      {"grid past FLT_MAX", 0.0f, FLT_MAX / 4.0f, NAN, NAN},  // origin + 8 cells overflows
      {"tiny cells", 0.0f, 1e-38f, NAN, NAN},
      {"denormal cells", 0.0f, 1e-44f, NAN, NAN},
      {"far origin, cells below its precision", 1e30f, 1.0f, NAN, NAN},
      {"inverted bounds", -1.0f, 0.25f, 1.0f, -1.0f},
      {"bounds at FLT_MAX", -1.0f, 0.25f, -FLT_MAX, FLT_MAX},
      {"bounds far outside the grid", -1.0f, 0.25f, 1e20f, 2e20f},
  };
  for (const Geometry& g : geometries) {
    SCOPED_TRACE(g.what);
    for (int shape = 0; shape < 3; ++shape) {
      format::Tree t = shape == 0 ? singleVoxel(8, 3, 4, 5) : shape == 1 ? fullGrid(8) : lonelyParents(8);
      place(&t, g.origin, g.origin, g.origin, g.voxel);
      if (!std::isnan(g.bmin))
        for (int a = 0; a < 3; ++a) {
          t.bounds_min[a] = g.bmin;
          t.bounds_max[a] = g.bmax;
        }
      for (int a = 0; a < 3; ++a)
        if (!std::isfinite(t.bounds_max[a])) t.bounds_max[a] = FLT_MAX;
      const SvoObject obj = test::toObject(t, g.what);
      for (const Camera& cam : cameras(obj))
        for (Transition tr : kTransitions)
          for (double l : lambdas(obj)) {
            const Render r = render(obj, cam, tr, l);
            // A camera built from a grid that is not finite or has no extent may be unusable:
            // then the renderer must refuse it with validateCamera's sentence.
            EXPECT_EQ(r.error, validateCamera(cam).message) << transitionName(tr) << " " << l;
          }
      // Where the grid is finite and has extent and the bounds are the grid's, the default view
      // of a full grid sees it. (Bounds elsewhere clip everything: renderers draw only inside
      // the header bounds grown to whole cells, see clipBox.)
      const Bounds gb = obj.gridBounds();
      const glm::vec3 e = gb.extent();
      const bool usable = std::isfinite(e.x) && e.x > 1e-6f * std::max(1.0f, std::fabs(gb.min.x));
      if (shape == 1 && usable && std::isnan(g.bmin)) {
        const Render r = render(obj, defaultCamera(gb, kW, kH), Transition::Discrete, 0.0);
        ASSERT_EQ(r.error, "");
        EXPECT_GT(covered(r.frame), 0u);
      }
    }
  }
}
