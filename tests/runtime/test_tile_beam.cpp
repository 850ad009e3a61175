// The tile beam and the packets (RenderOptions::beam and ::packet_lanes, docs/RUNTIME.md "Tile
// beam", "Packets") change which cells the CPU tracer tests and how, never what it draws:
// renders with and without them are compared bit for bit
// (colour, depth, node ids, coverage, voxel count) over shapes, baked meshes, projections,
// transitions and odd image sizes, and the beam never tests more cells than the walk from the
// root.
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/scene.h"

#include "baked_models.h"
#include "shapes.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

struct Case {
  std::string name;
  Camera camera;
};

// Views of an object: the default framing, close up, from inside the bounds, from below at a
// slant, orthographic, off-centre and jittered, with a near plane cutting the object, and at
// sizes that are not whole tiles.
std::vector<Case> viewsOf(const SvoObject& obj) {
  std::vector<Case> v;
  const Camera base = defaultCamera(obj.bounds(), 157, 93, 45.0);
  v.push_back({"default", base});
  Camera close = base;
  close.eye = close.target + (close.eye - close.target) * 0.35;
  v.push_back({"close", close});
  Camera inside = base;
  inside.eye = inside.target + (inside.eye - inside.target) * 0.05;
  v.push_back({"inside", inside});
  Camera below = base;
  below.eye = below.target + glm::dvec3(0.3, -1.1, 0.7) * glm::length(base.eye - base.target);
  below.width = 200;
  below.height = 130;
  v.push_back({"below", below});
  Camera axis = base;  // along an axis: rays parallel to grid planes
  axis.eye = axis.target + glm::dvec3(0.0, 0.0, 1.0) * glm::length(base.eye - base.target);
  v.push_back({"axis", axis});
  Camera ortho = base;
  ortho.projection = Projection::Orthographic;
  ortho.ortho_height = 0.7 * glm::length(obj.bounds().max - obj.bounds().min);
  v.push_back({"ortho", ortho});
  Camera shifted = base;
  shifted.shift_x = 11.5;
  shifted.shift_y = -7.25;
  shifted.jitter_x = 0.37;
  shifted.jitter_y = -0.41;
  v.push_back({"shift-jitter", shifted});
  Camera nearCut = close;
  nearCut.near_depth = 0.9 * glm::length(close.eye - close.target);
  v.push_back({"near-plane", nearCut});
  return v;
}

struct Look {
  double lambda;
  Transition transition;
  ShrinkShape shape;
};

void expectSame(const SvoObject& obj, const std::string& what, const std::vector<Look>& looks) {
  CpuRenderer r;
  for (const Case& c : viewsOf(obj)) {
    for (const Look& l : looks) {
      RenderOptions on;
      on.lambda = l.lambda;
      on.transition = l.transition;
      on.shape = l.shape;
      RenderOptions off = on;  // one ray at a time from the root: the reference
      off.beam = false;
      off.packet_lanes = 1;
      Frame b;
      ASSERT_EQ(r.render(obj, c.camera, off, &b).message, "");
      EXPECT_EQ(b.stats.beam_nodes, 0u);
      // The beam alone, packets of 4 and of 8 lanes (the 8-lane tracer where the CPU has AVX)
      // alone and with the beam.
      for (int variant = 0; variant < 5; ++variant) {
        RenderOptions v = on;
        v.beam = variant == 0 || variant >= 3;
        v.packet_lanes = variant == 0 ? 1 : (variant % 2 == 1 ? 4 : 8);
        Frame a;
        ASSERT_EQ(r.render(obj, c.camera, v, &a).message, "");
        const std::string at = what + " / " + c.name + " / lambda " + std::to_string(l.lambda) + " / " +
                               transitionName(l.transition) + (v.beam ? " / beam" : "") + " / lanes " + std::to_string(v.packet_lanes);
        EXPECT_EQ(a.color, b.color) << at;
        EXPECT_EQ(a.depth, b.depth) << at;
        EXPECT_EQ(a.ids, b.ids) << at;
        EXPECT_EQ(a.coverage, b.coverage) << at;
        EXPECT_EQ(a.stats.voxels_drawn, b.stats.voxels_drawn) << at;
        EXPECT_EQ(a.stats.pixels_covered, b.stats.pixels_covered) << at;
        if (v.packet_lanes == 1) {
          EXPECT_LE(a.stats.nodes_visited, b.stats.nodes_visited) << at;
        }
      }
    }
  }
}

std::vector<Look> looksFor(const SvoObject& obj) {
  const double f = obj.finestLevel();
  return {{f, Transition::Discrete, ShrinkShape::Clustered},
          {f - 0.3, Transition::Paper, ShrinkShape::Clustered},
          {f - 1.6, Transition::Paper, ShrinkShape::AlongFade},
          {f - 0.5, Transition::Paper, ShrinkShape::Uniform},
          {f - 0.7, Transition::Center, ShrinkShape::Clustered},
          {2.5, Transition::Paper, ShrinkShape::Clustered},
          {1.0, Transition::Discrete, ShrinkShape::Clustered},
          {0.0, Transition::Discrete, ShrinkShape::Clustered}};
}

// The beam does its job: it removes cell tests on a convex shell, a good part of them on a mesh
// whose rays cross filled cells before their hit (measured 17.9 -> 10 per ray on Wuson at
// 512^3, docs/BENCHMARKS.md), and far away, where most tiles hold nothing, never adds any.
void expectFewer(const SvoObject& obj, double ratio, const std::string& what) {
  Camera cam = defaultCamera(obj.bounds(), 320, 240, 45.0);
  cam.eye = cam.target + (cam.eye - cam.target) * 0.5;
  CpuRenderer r;
  RenderOptions on;
  on.lambda = obj.finestLevel();
  on.transition = Transition::Discrete;
  on.packet_lanes = 1;  // cell counts of one walk per ray
  // The figures are the cubes' (the baked files have slabs now): a ray that misses a slab walks
  // on past the beam's bound, so with slabs the beam removes a smaller share of the cell tests.
  on.voxel_shape = VoxelShape::Cube;
  RenderOptions off = on;
  off.beam = false;
  Frame a, b;
  ASSERT_EQ(r.render(obj, cam, on, &a).message, "");
  ASSERT_EQ(r.render(obj, cam, off, &b).message, "");
  EXPECT_EQ(a.color, b.color);
  EXPECT_LT(static_cast<double>(a.stats.nodes_visited), ratio * static_cast<double>(b.stats.nodes_visited)) << what;
  EXPECT_GT(a.stats.beam_nodes, 0u);
  // Far away and small: most tiles hold nothing and cost no cell test at all.
  Camera far = cam;
  far.eye = far.target + (cam.eye - cam.target) * 12.0;
  ASSERT_EQ(r.render(obj, far, on, &a).message, "");
  ASSERT_EQ(r.render(obj, far, off, &b).message, "");
  EXPECT_EQ(a.color, b.color);
  EXPECT_LE(a.stats.nodes_visited, b.stats.nodes_visited) << what;
}

}  // namespace

TEST(TileBeam, SameImagesOnShapes) {
  const SvoObject sphere = test::toObject(test::sphereShell(64));
  expectSame(sphere, "sphere shell 64", looksFor(sphere));
  const SvoObject box = test::toObject(test::solidBox(32));
  expectSame(box, "solid box 32", looksFor(box));
  const SvoObject plate = test::toObject(test::tiltedPlate(64));
  expectSame(plate, "tilted plate 64", looksFor(plate));
  const SvoObject open = test::toObject(test::plainShell(64, 0.3f, -1.0f));
  expectSame(open, "open shell 64", looksFor(open));
}

TEST(TileBeam, SameImagesOnBakedMeshes) {
  int ran = 0;
  for (const char* model : {"OBJ/spider.obj", "PLY/Wuson.ply", "OBJ/WusonOBJ.obj"}) {
    const SvoObject* obj = test::baked(model, 128);
    if (obj == nullptr) continue;
    ++ran;
    expectSame(*obj, model, looksFor(*obj));
  }
  if (ran == 0) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
}

TEST(TileBeam, TestsFewerCells) {
  expectFewer(test::toObject(test::sphereShell(128)), 0.95, "sphere shell 128");
  const SvoObject* wuson = test::baked("OBJ/WusonOBJ.obj", 256);
  if (wuson == nullptr) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
  expectFewer(*wuson, 0.7, "Wuson 256");
}

// The tile start node (RenderOptions::start_node, docs/RUNTIME.md "Tile start node") against
// the beam alone: the same frames over every view and look, one ray and packets; and it is used:
// over the views the rays test fewer cells with it (the lambdas deep enough for a start node).
TEST(TileBeam, StartNodeSameImages) {
  CpuRenderer r;
  for (const auto& [name, obj] : {std::pair<std::string, SvoObject>{"sphere shell 128", test::toObject(test::sphereShell(128))},
                                  {"tilted plate 64", test::toObject(test::tiltedPlate(64))}}) {
    for (const int lanes : {1, 8}) {
      std::uint64_t with = 0, without = 0;
      for (const Case& c : viewsOf(obj)) {
        for (const Look& l : looksFor(obj)) {
          RenderOptions off;
          off.lambda = l.lambda;
          off.transition = l.transition;
          off.shape = l.shape;
          off.packet_lanes = static_cast<unsigned>(lanes);
          off.start_node = false;
          RenderOptions on = off;
          on.start_node = true;
          Frame a, b;
          ASSERT_EQ(r.render(obj, c.camera, on, &a).message, "");
          ASSERT_EQ(r.render(obj, c.camera, off, &b).message, "");
          const std::string at = name + " / " + c.name + " / lambda " + std::to_string(l.lambda) + " / lanes " +
                                 std::to_string(lanes);
          EXPECT_EQ(a.color, b.color) << at;
          EXPECT_EQ(a.depth, b.depth) << at;
          EXPECT_EQ(a.ids, b.ids) << at;
          EXPECT_EQ(a.coverage, b.coverage) << at;
          EXPECT_EQ(a.stats.voxels_drawn, b.stats.voxels_drawn) << at;
          with += a.stats.nodes_visited;
          without += b.stats.nodes_visited;
        }
      }
      EXPECT_LT(with, without) << name << " / lanes " << lanes;
    }
  }
}

// Scenes: the beam per tile and instance, in the instance's space (rotated, sheared,
// non-uniformly scaled instances, overlapping and occluding each other), same images.
TEST(TileBeam, SameSceneImages) {
  auto shell = std::make_shared<const SvoObject>(test::toObject(test::sphereShell(64), "shell"));
  auto plate = std::make_shared<const SvoObject>(test::toObject(test::tiltedPlate(64), "plate"));
  Scene scene;
  ObjectHandle a = 0, b = 0;
  ASSERT_FALSE(scene.addObject(shell, &a));
  ASSERT_FALSE(scene.addObject(plate, &b));
  ASSERT_FALSE(scene.addInstance(a, Transform{}, 1, nullptr));
  ASSERT_FALSE(scene.addInstance(a, Transform::translation(1.3f, 0.2f, -1.0f) * Transform::rotation(37, 0.2f, 1, 0.4f) *
                                        Transform::scale(1.5f, 0.6f, 1.0f),
                                 2, nullptr));
  ASSERT_FALSE(scene.addInstance(b, Transform::translation(-0.9f, -0.3f, 0.6f) * Transform::rotation(-61, 1, 0.3f, 0), 3,
                                 nullptr));
  Transform shear = Transform::translation(0.2f, 1.1f, -0.4f);
  shear.m[4] = 0.45f;  // x += 0.45 y
  ASSERT_FALSE(scene.addInstance(b, shear, 4, nullptr));
  auto r = makeCpuSceneRenderer();
  for (const glm::dvec3& dir : {glm::dvec3(1.5, 1.25, 3.0), glm::dvec3(-2.0, 0.4, 0.9), glm::dvec3(0.1, -3.0, 0.2)}) {
    for (double lambda : {6.0, 5.4, 3.5}) {
      Camera cam;
      cam.eye = dir;
      cam.target = {0.0, 0.0, 0.0};
      cam.fov_deg = 50.0;
      cam.width = 141;
      cam.height = 97;
      SceneRenderOptions on;
      on.base.lambda = lambda;
      on.base.transition = Transition::Paper;
      SceneRenderOptions off = on;
      off.base.beam = false;
      Frame fa, fb;
      SceneStats sa, sb;
      ASSERT_FALSE(renderSceneToFrame(*r, scene, cameraBasis(cam), on, &fa, &sa));
      ASSERT_FALSE(renderSceneToFrame(*r, scene, cameraBasis(cam), off, &fb, &sb));
      const std::string at = "lambda " + std::to_string(lambda);
      EXPECT_EQ(fa.color, fb.color) << at;
      EXPECT_EQ(fa.depth, fb.depth) << at;
      EXPECT_EQ(fa.ids, fb.ids) << at;
      EXPECT_EQ(fa.instance_ids, fb.instance_ids) << at;
      EXPECT_EQ(fa.coverage, fb.coverage) << at;
      EXPECT_EQ(sa.total.voxels_drawn, sb.total.voxels_drawn) << at;
      EXPECT_GT(fa.stats.pixels_covered, 1000u) << at;
      EXPECT_LE(sa.total.nodes_visited, sb.total.nodes_visited) << at;
    }
  }
}
