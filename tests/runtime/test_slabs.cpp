// Voxel shape: slabs (renderer.h VoxelShape, docs/RUNTIME.md "Voxel shape: slabs") in the CPU
// tracers, on trees whose slabs the test sets itself: one hand-built voxel against the analytic
// cube ∩ slab (coverage and depth), the transition's end points and continuity with slabs,
// packets and the beam against one ray, node granularity, and flat planar faces; the tracers'
// normal decode against the format's.
#include "../../runtime/src/cpu_trace.h"
#include "../format/test_trees.h"
#include "shapes.h"
#include "svo/format/slab.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/scene.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

glm::dvec3 closestOnSphere(const glm::dvec3& x, double r) {
  const double l = glm::length(x);
  return l > 0 ? x * (r / l) : glm::dvec3(r, 0, 0);
}
glm::dvec3 closestOnBox(const glm::dvec3& x, const glm::dvec3& h) {
  glm::dvec3 p = glm::clamp(x, -h, h);
  if (p != x) return p;  // outside: the clamp is the closest point
  int best = 0;
  for (int a = 1; a < 3; ++a)
    if (h[a] - std::fabs(x[a]) < h[best] - std::fabs(x[best])) best = a;
  p[best] = x[best] < 0 ? -h[best] : h[best];
  return p;
}

// A solid block under the tilted plane dot(x, m) <= k inside [-0.8, 0.8]^3 (normal m
// everywhere), and its top plane's closest point.
const glm::dvec3 kTilt = glm::normalize(glm::dvec3(0.21, -0.13, 1.0));
constexpr double kTiltK = 0.1;
format::Tree tiltedBlock(std::uint32_t res) {
  const float voxel = 2.0f / static_cast<float>(res);
  const glm::dvec3 m = kTilt;
  return test::voxelize(res, {-1, -1, -1}, voxel, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    test::LeafSample s;
    double lowest = 0;
    bool inBox = true;
    for (int a = 0; a < 3; ++a) {
      lowest += m[a] * (m[a] > 0 ? lo[a] : hi[a]);
      inBox = inBox && hi[a] > -0.8f && lo[a] < 0.8f;
    }
    s.occupied = inBox && lowest <= kTiltK;
    s.color = {200, 180, 120};
    s.normal = {static_cast<float>(m.x), static_cast<float>(m.y), static_cast<float>(m.z)};
    return s;
  });
}
glm::dvec3 closestOnTilt(const glm::dvec3& x) { return x - (glm::dot(x, kTilt) - kTiltK) * kTilt; }
double boxSide(const glm::dvec3& x, const glm::dvec3& h) {
  return std::max({std::fabs(x.x) - h.x, std::fabs(x.y) - h.y, std::fabs(x.z) - h.z});
}

struct SlabShape {
  const char* name;
  SvoObject cubes;  // the tree without slabs (format 1.0)
  SvoObject slabs;  // the same tree with them
};
std::vector<SlabShape>& slabShapes() {
  static std::vector<SlabShape> v = [] {
    std::vector<SlabShape> s;
    auto add = [&](const char* name, format::Tree t, const test::Surface& f) {
      SvoObject a = test::toObject(t, name);
      test::addSlabs(&t, f);
      SvoObject b = test::toObject(t, name);
      s.push_back({name, std::move(a), std::move(b)});
    };
    const glm::dvec3 half(0.55, 0.4, 0.3);
    add("sphere", test::sphereShell(64),
        {[](const glm::dvec3& x) { return closestOnSphere(x, 0.8); },
         [](const glm::dvec3& x) { return glm::length(x) - 0.8; }});
    add("box", test::solidBox(64),
        {[=](const glm::dvec3& x) { return closestOnBox(x, half); }, [=](const glm::dvec3& x) { return boxSide(x, half); }});
    // The block's top plane only (its sides keep whole cubes: the test looks at the top).
    add("tilt", tiltedBlock(64), {closestOnTilt, [](const glm::dvec3& x) { return glm::dot(x, kTilt) - kTiltK; }});
    return s;
  }();
  return v;
}

Frame renderWith(const SvoObject& obj, const Camera& cam, RenderOptions o) {
  CpuRenderer r;
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "");
  return f;
}
Frame renderAt(const SvoObject& obj, const Camera& cam, double lambda, Transition t) {
  RenderOptions o;
  o.lambda = lambda;
  o.transition = t;
  return renderWith(obj, cam, o);
}

Camera viewOf(const SvoObject& obj, std::uint32_t w, std::uint32_t h, glm::dvec3 dir) {
  Camera c = frontCamera(obj.bounds(), w, h, 40.0);
  const double d = glm::length(c.eye - c.target);
  c.eye = c.target + glm::normalize(dir) * d;
  return c;
}
const glm::dvec3 kViews[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}};

// Bit-for-bit equality of two frames' pictures (colour, coverage, depth, ids).
bool sameFrames(const Frame& a, const Frame& b) {
  return a.color == b.color && a.coverage == b.coverage && a.ids == b.ids && a.depth.size() == b.depth.size() &&
         std::memcmp(a.depth.data(), b.depth.data(), a.depth.size() * sizeof(float)) == 0;
}

std::uint64_t covered(const Frame& f) {
  std::uint64_t n = 0;
  for (std::uint8_t c : f.coverage) n += c;
  return n;
}

}  // namespace

// The tracers decode a normal per drawn box (a slab's planes are oriented by it) with a table for
// the per-byte step (cpu_trace.cpp decodeNormal): every one of the 65536 codes gives the
// format's decodeNormalOct16 bit for bit.
TEST(Slabs, TracerNormalDecodeIsTheFormats) {
  std::uint32_t differ = 0;
  for (std::uint32_t code = 0; code < 65536u; ++code) {
    const std::uint16_t c = static_cast<std::uint16_t>(code);
    const std::array<float, 3> f = format::decodeNormalOct16(c);
    const glm::vec3 t = detail::decodeNormal(c);
    if (std::memcmp(f.data(), &t.x, sizeof(float)) != 0 || std::memcmp(f.data() + 1, &t.y, sizeof(float)) != 0 ||
        std::memcmp(f.data() + 2, &t.z, sizeof(float)) != 0) {
      if (differ++ < 5) ADD_FAILURE() << "code " << code << ": " << t.x << " " << t.y << " " << t.z;
    }
  }
  EXPECT_EQ(differ, 0u);
}

// The file's slabs are exposed per level; format 1.0 trees have none.
TEST(Slabs, ObjectExposesSlabs) {
  const SlabShape& s = slabShapes()[0];
  EXPECT_FALSE(s.cubes.hasSlabs());
  EXPECT_EQ(s.cubes.slabs(0), nullptr);
  ASSERT_TRUE(s.slabs.hasSlabs());
  for (std::uint32_t l = 0; l < s.slabs.levelCount(); ++l) EXPECT_NE(s.slabs.slabs(l), nullptr);
  EXPECT_EQ(s.slabs.slabs(s.slabs.levelCount()), nullptr);
  EXPECT_FALSE(SvoObject().hasSlabs());
  VoxelShape v = VoxelShape::Cube;
  EXPECT_TRUE(parseVoxelShape("auto", &v));
  EXPECT_EQ(v, VoxelShape::Auto);
  EXPECT_TRUE(parseVoxelShape("cube", &v));
  EXPECT_EQ(v, VoxelShape::Cube);
  EXPECT_FALSE(parseVoxelShape("slab", &v));
  EXPECT_STREQ(voxelShapeName(VoxelShape::Auto), "auto");
  RenderOptions bad;
  bad.voxel_shape = static_cast<VoxelShape>(7);
  EXPECT_EQ(validateOptions(s.slabs, bad).message, "voxel shape must be Auto or Cube");
}

// One voxel of a 2^3 grid with a thin slab at a known offset and normal: every pixel's coverage
// and depth is the analytic entry of its ray into cube ∩ slab (computed in double), apart from
// rays within 1e-4 voxel of the shape's boundary; the root drawn alone (lambda 0) likewise with
// the root's own slab. VoxelShape::Cube draws the whole cubes.
TEST(Slabs, OneVoxelMatchesTheAnalyticShape) {
  const auto nq = format::encodeNormalOct16(0.45f, -0.3f, 0.84f);
  format::Tree t = test::buildTree(2, {test::Leaf{1, 0, 1, {200, 60, 30}, nq}});
  t.voxel_size = 0.5f;
  for (int a = 0; a < 3; ++a) {
    t.grid_origin[a] = -0.5f;
    t.bounds_min[a] = -0.5f;
    t.bounds_max[a] = 0.5f;
  }
  const std::uint8_t leafSlab = (20u << 3) | 2u, rootSlab = (9u << 3) | 4u;
  t.levels[0].slabs = {rootSlab};
  t.levels[1].slabs = {leafSlab};
  const SvoObject obj = test::toObject(t, "one voxel");
  struct Case {
    double lambda;
    glm::dvec3 lo;
    double s;
    std::uint8_t slab;
  };
  const Case cases[] = {{1.0, {0.0, -0.5, 0.0}, 0.5, leafSlab}, {0.0, {-0.5, -0.5, -0.5}, 1.0, rootSlab}};
  for (const Case& c : cases) {
    const auto nd = format::decodeNormalOct16(t.levels[c.lambda > 0 ? 1 : 0].normals[0]);
    const glm::dvec3 n(nd[0], nd[1], nd[2]);
    const format::Slab sl = format::decodeSlab(c.slab);
    const glm::dvec3 centre = c.lo + glm::dvec3(0.5 * c.s);
    const double eLo = glm::dot(n, centre) + c.s * (sl.offset - sl.half);
    const double eHi = glm::dot(n, centre) + c.s * (sl.offset + sl.half);
    std::uint64_t cut = 0;
    for (const glm::dvec3 eye : {glm::dvec3(1.1, 0.7, 1.6), glm::dvec3(-0.4, -1.5, 0.9), glm::dvec3(0.2, 0.1, -2.0)}) {
      Camera cam;
      cam.eye = eye;
      cam.target = glm::dvec3(0.0);
      cam.width = 96;
      cam.height = 80;
      cam.fov_deg = 50;
      RenderOptions o;
      o.lambda = c.lambda;
      const Frame f = renderWith(obj, cam, o);
      const CameraBasis b = cameraBasis(cam);
      std::uint64_t checked = 0, hits = 0, bad = 0;
      for (std::uint32_t y = 0; y < cam.height; ++y) {
        for (std::uint32_t x = 0; x < cam.width; ++x) {
          const glm::dvec3 ro(b.rayOrigin(x, y)), rd(b.rayDirection(x, y));
          // Entry and exit of the cube, then of the slab; the margin: how far the ray passes
          // from the shape's boundary, in t.
          double te = -1e30, tx = 1e30;
          for (int a = 0; a < 3; ++a) {
            const double t0 = (c.lo[a] - ro[a]) / rd[a], t1 = (c.lo[a] + c.s - ro[a]) / rd[a];
            te = std::max(te, std::min(t0, t1));
            tx = std::min(tx, std::max(t0, t1));
          }
          const double an = glm::dot(n, rd), q = glm::dot(n, ro);
          const double s0 = (eLo - q) / an, s1 = (eHi - q) / an;
          te = std::max(te, std::min(s0, s1));
          tx = std::min(tx, std::max(s0, s1));
          const std::size_t p = static_cast<std::size_t>(y) * cam.width + x;
          const double len = glm::length(rd);
          if (std::fabs(tx - te) * len < 1e-4 * c.s) continue;  // grazing
          ++checked;
          const bool hit = te < tx && tx > 0;
          hits += hit;
          if (hit != (f.coverage[p] != 0)) {
            ++bad;
            continue;
          }
          if (hit && std::fabs(f.depth[p] - std::max(te, 0.0)) * len > 1e-4 * c.s) ++bad;
        }
      }
      EXPECT_EQ(bad, 0u) << "lambda " << c.lambda << " of " << checked << " checked";
      EXPECT_GT(hits, 100u) << "lambda " << c.lambda;
      EXPECT_LT(hits, checked);
      RenderOptions oc = o;
      oc.voxel_shape = VoxelShape::Cube;
      const std::uint64_t cube = covered(renderWith(obj, cam, oc));
      EXPECT_LE(covered(f), cube + 4) << "slab ⊂ cube, up to grazing pixels";
      cut += cube - std::min(cube, covered(f));
    }
    EXPECT_GT(cut, 200u) << "the slab cuts the cube (lambda " << c.lambda << ")";
  }
}

// Cube mode on a slab file is the format 1.0 picture bit for bit; auto on a slab file is not.
TEST(Slabs, CubeModeIgnoresTheSlabs) {
  for (SlabShape& s : slabShapes()) {
    const Camera cam = viewOf(s.cubes, 160, 120, kViews[0]);
    for (double lambda : {3.0, 4.5, 6.0}) {
      RenderOptions o;
      o.lambda = lambda;
      const Frame a = renderWith(s.cubes, cam, o);
      const Frame b = renderWith(s.slabs, cam, o);
      o.voxel_shape = VoxelShape::Cube;
      const Frame c = renderWith(s.slabs, cam, o);
      EXPECT_TRUE(sameFrames(a, c)) << s.name << " " << lambda;
      EXPECT_FALSE(sameFrames(a, b)) << s.name << " " << lambda;
      EXPECT_LE(covered(b), covered(a)) << s.name << " " << lambda;  // slab ⊂ cube
    }
  }
}

// The transition's end points with slabs (Transitions.WeightZeroMatchesCoarserLevel and
// WeightOneConvergesToFinerLevel with the same tolerances): w = 0 draws the parent's shape
// restricted to each child cell, w -> 1 the child's.
TEST(Slabs, TransitionEndPoints) {
  for (SlabShape& s : slabShapes()) {
    const SvoObject& obj = s.slabs;
    for (const glm::dvec3& dir : kViews) {
      const Camera cam = viewOf(obj, 160, 120, dir);
      for (std::uint32_t L = 1; L < obj.finestLevel(); ++L) {
        const Frame d = renderAt(obj, cam, L, Transition::Discrete);
        for (Transition t : {Transition::Paper, Transition::Center}) {
          const Frame f = renderAt(obj, cam, L, t);
          const PixelDiff pd = comparePixels(d, f, 1);
          ASSERT_GT(pd.covered_union, 1000u) << s.name;
          EXPECT_LE(pd.pixels_over, 0u) << s.name << " L=" << L << " " << transitionName(t);
          EXPECT_LE(static_cast<double>(pd.pixels_differ), 0.001 * static_cast<double>(pd.covered_union))
              << s.name << " L=" << L << " " << transitionName(t);
          EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.001 * static_cast<double>(pd.covered_union))
              << s.name << " L=" << L << " " << transitionName(t);
        }
        const Frame d1 = renderAt(obj, cam, L + 1, Transition::Discrete);
        const Frame f1 = renderAt(obj, cam, L + 0.99999, Transition::Paper);
        const PixelDiff pd = comparePixels(d1, f1, 1);
        EXPECT_LE(static_cast<double>(pd.pixels_over), 0.001 * static_cast<double>(pd.covered_union))
            << s.name << " L=" << L;
        EXPECT_LE(static_cast<double>(pd.coverage_differ), 0.001 * static_cast<double>(pd.covered_union))
            << s.name << " L=" << L;
      }
    }
  }
}

// Continuity in w with slabs (Transitions.SweepContinuity's measure and bound): 16 steps of
// lambda across a level change the image evenly (C <= 1.5), and each step's change in covered
// pixels is a small part of the level's change.
TEST(Slabs, SweepContinuity) {
  struct Case { std::size_t shape; std::uint32_t L; };
  const Case cases[] = {{0, 3}, {0, 4}, {1, 3}, {2, 4}};
  for (const Case& c : cases) {
    SlabShape& s = slabShapes()[c.shape];
    const Camera cam = viewOf(s.slabs, 160, 120, kViews[0]);
    std::vector<Frame> frames;
    std::vector<double> steps;
    for (int k = 0; k <= 16; ++k) {
      frames.push_back(renderAt(s.slabs, cam, c.L + k / 16.0, Transition::Paper));
      if (k > 0) steps.push_back(meanAbsDiff(frames[static_cast<std::size_t>(k) - 1], frames.back()));
    }
    const double C = continuityRatio(steps);
    std::printf("slabs %s L=%u: C paper %.3f\n", s.name, c.L, C);
    EXPECT_LE(C, 1.5) << s.name << " L=" << c.L;
    EXPECT_GT(C, 1.0);
  }
}

// The setting of GlTransitions.SweepContinuityWithSlabs (resolution 32, 128x96, defaultCamera):
// the box's faces cross its level-4 cells at one fraction, so its redundant cells' slivers of
// the parent's slab (sheets parallel to a cell face) used to vanish together when the shrinking
// box's face passed them (C 3.32 at L = 3, 594 pixels lost in one step of 16). With the boxes
// fitted to the slab (cpu_trace.cpp fitToSlab) the sweep is as even as the cube sweeps' bound
// and no piece detaches (measured C: sphere 1.16 / 1.11, box 1.24 / 1.15 at L = 3 / 4).
TEST(Slabs, SweepContinuityAt32) {
  const glm::dvec3 half(0.55, 0.4, 0.3);
  format::Tree sphere = test::sphereShell(32);
  test::addSlabs(&sphere, {[](const glm::dvec3& x) { return closestOnSphere(x, 0.8); },
                           [](const glm::dvec3& x) { return glm::length(x) - 0.8; }});
  format::Tree box = test::solidBox(32);
  test::addSlabs(&box, {[=](const glm::dvec3& x) { return closestOnBox(x, half); },
                        [=](const glm::dvec3& x) { return boxSide(x, half); }});
  const SvoObject objs[2] = {test::toObject(sphere, "sphere32"), test::toObject(box, "box32")};
  for (const SvoObject& obj : objs) {
    Camera cam = defaultCamera(obj.bounds(), 128, 96, 40.0);
    cam.eye = cam.target + glm::normalize(kViews[0]) * glm::length(cam.eye - cam.target);
    for (std::uint32_t L : {3u, 4u}) {
      std::vector<Frame> frames;
      std::vector<double> steps;
      for (int k = 0; k <= 16; ++k) {
        frames.push_back(renderAt(obj, cam, L + k / 16.0, Transition::Paper));
        if (k > 0) steps.push_back(meanAbsDiff(frames[static_cast<std::size_t>(k) - 1], frames.back()));
      }
      std::uint64_t fragments = 0;
      for (std::size_t k = 1; k < 16; ++k)
        fragments += topologyChange(frames[k].coverage, frames[0].coverage, frames[16].coverage, frames[k].width,
                                    frames[k].height)
                         .new_fragments;
      const double C = continuityRatio(steps);
      std::printf("slabs %s L=%u: C paper %.3f, new fragments %llu\n", obj.name().c_str(), L, C,
                  static_cast<unsigned long long>(fragments));
      EXPECT_LE(C, 1.5) << obj.name() << " L=" << L;
      EXPECT_GT(C, 1.0);
      EXPECT_EQ(fragments, 0u) << obj.name() << " L=" << L;
    }
  }
}

// Packets (8 and 4 lanes) and the tile beam give exactly the one-ray tracer's frames with slabs,
// under every transition, mid-transition and at the finest level, and under node granularity.
TEST(Slabs, PacketsAndBeamMatchOneRay) {
  for (SlabShape& s : slabShapes()) {
    for (const glm::dvec3& dir : kViews) {
      const Camera cam = viewOf(s.slabs, 133, 101, dir);
      for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
        for (double lambda : {2.0, 3.3, 4.7, 6.0}) {
          RenderOptions ref;
          ref.lambda = lambda;
          ref.transition = t;
          ref.packet_lanes = 1;
          ref.beam = false;
          const Frame r = renderWith(s.slabs, cam, ref);
          for (unsigned lanes : {1u, 4u, 8u})
            for (bool beam : {false, true}) {
              RenderOptions o = ref;
              o.packet_lanes = lanes;
              o.beam = beam;
              EXPECT_TRUE(sameFrames(r, renderWith(s.slabs, cam, o)))
                  << s.name << " " << transitionName(t) << " " << lambda << " lanes " << lanes << " beam " << beam;
            }
        }
      }
      // Node granularity: each node's own w blends the planes; packets and beam still agree.
      RenderOptions ref;
      ref.node_lod.enabled = true;
      ref.node_lod.form = NodeLodForm::Linear;
      ref.node_lod.a = 7.0;
      ref.node_lod.b = 1.2;
      ref.packet_lanes = 1;
      ref.beam = false;
      const Frame r = renderWith(s.slabs, cam, ref);
      EXPECT_GT(covered(r), 1000u);
      for (unsigned lanes : {4u, 8u}) {
        RenderOptions o = ref;
        o.packet_lanes = lanes;
        o.beam = true;
        EXPECT_TRUE(sameFrames(r, renderWith(s.slabs, cam, o))) << s.name << " node lanes " << lanes;
      }
    }
  }
}

// A tilted planar face at the finest level is flat with slabs: seen straight down through an
// orthographic camera, depth along every row is linear in x up to the slabs' quantization
// (under 0.1 voxel from the row's least-squares line), where cubes leave stair steps of about
// a voxel (asserted over 0.3 voxel, to show the test can fail).
TEST(Slabs, PlanarFaceRendersFlat) {
  const SlabShape& s = slabShapes()[2];
  Camera cam;
  cam.projection = Projection::Orthographic;
  cam.target = glm::dvec3(0.0, 0.0, kTiltK);
  cam.eye = cam.target + 3.0 * kTilt;
  cam.ortho_height = 0.8;
  cam.width = 160;
  cam.height = 160;
  const double voxel = 2.0 / 64;
  double worst[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    RenderOptions o;
    o.lambda = s.slabs.finestLevel();
    o.voxel_shape = k == 0 ? VoxelShape::Auto : VoxelShape::Cube;
    const Frame f = renderWith(s.slabs, cam, o);
    for (std::uint32_t y = 10; y < cam.height - 10; y += 7) {
      std::vector<double> xs, zs;
      for (std::uint32_t x = 10; x < cam.width - 10; ++x) {
        const std::size_t p = static_cast<std::size_t>(y) * cam.width + x;
        ASSERT_TRUE(f.coverage[p]) << "row " << y << " x " << x;
        xs.push_back(x);
        zs.push_back(f.depth[p]);
      }
      const double n = static_cast<double>(xs.size());
      double sx = 0, sz = 0, sxx = 0, sxz = 0;
      for (std::size_t i = 0; i < xs.size(); ++i) {
        sx += xs[i];
        sz += zs[i];
        sxx += xs[i] * xs[i];
        sxz += xs[i] * zs[i];
      }
      const double slope = (n * sxz - sx * sz) / (n * sxx - sx * sx), icpt = (sz - slope * sx) / n;
      for (std::size_t i = 0; i < xs.size(); ++i)
        worst[k] = std::max(worst[k], std::fabs(zs[i] - (icpt + slope * xs[i])) / voxel);
    }
  }
  std::printf("tilted face: largest depth step off the row's line %.3f voxel with slabs, %.3f with cubes\n",
              worst[0], worst[1]);
  EXPECT_LT(worst[0], 0.1);
  EXPECT_GT(worst[1], 0.3);
}

// Scenes: the scene renderer takes the voxel shape from its base options (initContext), and an
// instance's rays are traced in the object's space, where the planes are. An identity instance
// of a slab object is the object render bit for bit; a quarter turn with a power-of-two
// translation (exact in float) gives the same coverage and ids, and depth to 1e-5, as the object
// seen by the camera moved by the inverse; VoxelShape::Cube in the base options draws cubes.
TEST(Slabs, SceneInstancesDrawTheSlabs) {
  const SlabShape& sh = slabShapes()[0];
  auto obj = std::make_shared<const SvoObject>(test::toObject([] {
    format::Tree t = test::sphereShell(64);
    test::addSlabs(&t, {[](const glm::dvec3& x) { return x * (0.8 / glm::length(x)); },
                        [](const glm::dvec3& x) { return glm::length(x) - 0.8; }});
    return t;
  }(), "sphere slabs"));
  ASSERT_TRUE(obj->hasSlabs());
  auto renderScene = [](const Scene& scene, const Camera& cam, const RenderOptions& o) {
    auto r = makeCpuSceneRenderer();
    SceneRenderOptions so;
    so.base = o;
    Frame f;
    SceneStats st;
    const Error e = renderSceneToFrame(*r, scene, cameraBasis(cam), so, &f, &st);
    EXPECT_FALSE(e) << e.message;
    return f;
  };
  const Camera cam = viewOf(sh.slabs, 160, 120, kViews[0]);
  Scene s;
  ObjectHandle oh;
  ASSERT_FALSE(s.addObject(obj, &oh));
  ASSERT_FALSE(s.addInstance(oh, Transform{}, 1, nullptr));
  for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
    for (double lambda : {2.0, 3.4, 4.75, 6.0}) {
      RenderOptions o;
      o.transition = t;
      o.lambda = lambda;
      const Frame ref = renderWith(*obj, cam, o);
      const Frame sf = renderScene(s, cam, o);
      EXPECT_EQ(sf.color, ref.color) << transitionName(t) << " " << lambda;
      EXPECT_EQ(sf.depth, ref.depth) << transitionName(t) << " " << lambda;
      EXPECT_EQ(sf.ids, ref.ids) << transitionName(t) << " " << lambda;
      o.voxel_shape = VoxelShape::Cube;
      EXPECT_EQ(renderScene(s, cam, o).coverage, renderWith(sh.cubes, cam, o).coverage);
    }
  }
  const Transform tr = Transform::translation(4, -2, 8) * Transform::rotation(90, 0, 1, 0);
  Scene s2;
  ASSERT_FALSE(s2.addObject(obj, &oh));
  ASSERT_FALSE(s2.addInstance(oh, tr, 1, nullptr));
  const Transform inv = tr.inverse();
  auto apply = [](const Transform& m, const glm::dvec3& p, double w) {
    return glm::dvec3(m.m[0] * p.x + m.m[4] * p.y + m.m[8] * p.z + m.m[12] * w,
                      m.m[1] * p.x + m.m[5] * p.y + m.m[9] * p.z + m.m[13] * w,
                      m.m[2] * p.x + m.m[6] * p.y + m.m[10] * p.z + m.m[14] * w);
  };
  Camera world = cam;
  world.eye = apply(tr, cam.eye, 1.0);
  world.target = apply(tr, cam.target, 1.0);
  world.up = apply(tr, cam.up, 0.0);
  Camera local = world;
  local.eye = apply(inv, world.eye, 1.0);
  local.target = apply(inv, world.target, 1.0);
  local.up = apply(inv, world.up, 0.0);
  RenderOptions o;
  o.lambda = 4.5;
  const Frame ref = renderWith(*obj, local, o);
  const Frame sf = renderScene(s2, world, o);
  EXPECT_EQ(sf.coverage, ref.coverage);
  EXPECT_EQ(sf.ids, ref.ids);
  // Depth to rounding: the plane's dot products sum the permuted components in another order
  // (the cubes' per-axis planes are exact permutations, the slab's dot(n, d) is not).
  ASSERT_EQ(sf.depth.size(), ref.depth.size());
  double worst = 0;
  for (std::size_t p = 0; p < ref.depth.size(); ++p)
    if (ref.coverage[p]) worst = std::max(worst, std::fabs(static_cast<double>(sf.depth[p]) - ref.depth[p]) / ref.depth[p]);
  EXPECT_LT(worst, 1e-5);
  EXPECT_GT(covered(ref), 1000u);
}
