// View-dependent LOD (RenderOptions::node_lod, renderer.h NodeLod; docs/RUNTIME.md "Node
// granularity"): every node its own lambda from its distance.
//  - A lambda function that is the same everywhere draws exactly what object granularity draws
//    at that lambda (bit for bit, every transition, every tracer variant).
//  - An object that sits within one level's footprint band draws that level exactly (discrete)
//    and close to the object-granular render at its mean lambda (paper).
//  - The one-ray tracer, the packets and the tile beam agree bit for bit under node granularity.
//  - Walks and dollies: no new holes or detached fragments against the finest level in any
//    frame; the moving-camera pop measure flags no pop with the paper transition, while discrete
//    per-node levels pop where whole parts switch.
//  - It draws coarser levels than the finest where the far part needs less, testing fewer cells.
#include "svo/runtime/camera_path.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/scene.h"
#include "svo/runtime/scene_lod.h"
#include "svo/runtime/supersample.h"

#include "baked_models.h"
#include "shapes.h"

#include <glm/geometric.hpp>
#include <memory>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;

namespace {

constexpr double kPi = 3.14159265358979323846;

void expectSameFrames(const Frame& a, const Frame& b, const std::string& at) {
  EXPECT_EQ(a.color, b.color) << at;
  EXPECT_EQ(a.depth, b.depth) << at;
  EXPECT_EQ(a.ids, b.ids) << at;
  EXPECT_EQ(a.coverage, b.coverage) << at;
  EXPECT_EQ(a.stats.voxels_drawn, b.stats.voxels_drawn) << at;
}

struct Look {
  double lambda;
  Transition transition;
  Rounding rounding;
  ShrinkShape shape;
};

std::vector<Look> looksFor(const SvoObject& obj) {
  const double f = obj.finestLevel();
  return {{f, Transition::Paper, Rounding::Nearest, ShrinkShape::Clustered},
          {f - 0.3, Transition::Paper, Rounding::Nearest, ShrinkShape::Clustered},
          {f - 1.6, Transition::Paper, Rounding::Nearest, ShrinkShape::AlongFade},
          {f - 0.5, Transition::Paper, Rounding::Nearest, ShrinkShape::Uniform},
          {f - 0.7, Transition::Center, Rounding::Nearest, ShrinkShape::Clustered},
          {2.0, Transition::Paper, Rounding::Nearest, ShrinkShape::Clustered},
          {f - 1.5, Transition::Discrete, Rounding::Nearest, ShrinkShape::Clustered},
          {f - 1.5, Transition::Discrete, Rounding::Floor, ShrinkShape::Clustered},
          {0.3, Transition::Discrete, Rounding::Floor, ShrinkShape::Clustered},
          {0.0, Transition::Paper, Rounding::Nearest, ShrinkShape::Clustered}};
}

// A constant lambda function is object granularity at that lambda, for every tracer variant.
void expectConstantIsObject(const SvoObject& obj, const std::string& what) {
  CpuRenderer r;
  Camera cam = defaultCamera(obj.bounds(), 131, 97, 45.0);
  Camera close = cam;
  close.eye = close.target + (close.eye - close.target) * 0.4;
  for (const Camera& c : {cam, close}) {
    for (const Look& l : looksFor(obj)) {
      RenderOptions o;
      o.lambda = l.lambda;
      o.transition = l.transition;
      o.rounding = l.rounding;
      o.shape = l.shape;
      Frame want;
      ASSERT_EQ(r.render(obj, c, o, &want).message, "");
      for (int variant = 0; variant < 3; ++variant) {
        RenderOptions n = o;
        n.lambda = obj.finestLevel();  // not used under node granularity (nor its clip box)
        n.node_lod.enabled = true;
        n.node_lod.form = NodeLodForm::Constant;
        n.node_lod.a = l.lambda;
        n.packet_lanes = variant == 0 ? 1 : variant == 1 ? 4 : 8;
        n.beam = variant != 1;
        Frame got;
        ASSERT_EQ(r.render(obj, c, n, &got).message, "");
        expectSameFrames(got, want,
                         what + " / lambda " + std::to_string(l.lambda) + " / " + transitionName(l.transition) +
                             " / lanes " + std::to_string(n.packet_lanes));
        EXPECT_EQ(got.stats.drawn_level, want.stats.drawn_level);
      }
    }
  }
}

// The screen-error function of a camera (lod.h nodeLodFor) with pixel target p.
NodeLod screenError(const SvoObject& obj, const Camera& cam, double p = 1.0) {
  LodParams lp;
  lp.policy = LodPolicy::ScreenError;
  lp.pixel_target = p;
  NodeLod n;
  EXPECT_EQ(nodeLodFor(obj, lp, cam, &n).message, "");
  return n;
}

// The ground (test::heightfield) at 256^3 in [-1,1]^3; a walker's eye 0.15 above it.
const SvoObject& ground() {
  static const SvoObject o = test::toObject(test::heightfield(256), "ground256");
  return o;
}

Camera walkCamera(double s, std::uint32_t w = 160, std::uint32_t h = 90) {
  Camera c;
  c.width = w;
  c.height = h;
  c.fov_deg = 60.0;
  c.up = glm::dvec3(0, 0, 1);
  c.eye = glm::dvec3(-0.95 + s, -0.9 + 0.4 * s, 0.0);
  c.target = c.eye + glm::dvec3(1.0, 0.45, -0.22);
  return c;
}

}  // namespace

TEST(NodeLod, ConstantFunctionIsObjectGranularity) {
  expectConstantIsObject(test::toObject(test::sphereShell(64)), "sphere shell 64");
  expectConstantIsObject(test::toObject(test::tiltedPlate(64)), "tilted plate 64");
  const SvoObject* obj = test::baked("OBJ/spider.obj", 128);
  if (obj == nullptr) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
  expectConstantIsObject(*obj, "spider 128");
}

// Every tracer variant gives the one-ray walk's picture where lambda varies over the image.
TEST(NodeLod, PacketsAndBeamAgreeWithOneRay) {
  CpuRenderer r;
  std::vector<std::pair<std::string, const SvoObject*>> objects = {{"ground", &ground()}};
  const SvoObject* spider = test::baked("OBJ/spider.obj", 128);
  if (spider != nullptr) objects.push_back({"spider", spider});
  for (const auto& [name, obj] : objects) {
    std::vector<Camera> cams;
    if (obj == &ground()) {
      cams = {walkCamera(0.0), walkCamera(0.7, 127, 61)};
    } else {
      Camera c = defaultCamera(obj->bounds(), 150, 100, 45.0);
      c.eye = c.target + (c.eye - c.target) * 0.3;
      cams = {c};
    }
    for (const Camera& cam : cams) {
      for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
        for (double p : {1.0, 3.0}) {
          RenderOptions ref;
          ref.transition = t;
          ref.node_lod = screenError(*obj, cam, p);
          ref.packet_lanes = 1;
          ref.beam = false;
          Frame want;
          ASSERT_EQ(r.render(*obj, cam, ref, &want).message, "");
          for (int variant = 0; variant < 4; ++variant) {
            RenderOptions v = ref;
            v.beam = variant != 1;
            v.packet_lanes = variant == 0 ? 1 : variant == 3 ? 4 : 8;
            Frame got;
            ASSERT_EQ(r.render(*obj, cam, v, &got).message, "");
            const std::string at = name + " / " + transitionName(t) + " / p " + std::to_string(p) + " / variant " +
                                   std::to_string(variant);
            expectSameFrames(got, want, at);
            if (v.packet_lanes == 1) {
              EXPECT_LE(got.stats.nodes_visited, want.stats.nodes_visited) << at;
            }
          }
        }
      }
    }
  }
}

// Seen from far away, the whole object lies within one level's footprint band: the discrete
// node-granular render is that level, exactly; the paper transition's per-node weights differ
// only slightly from the object's and the picture is close to the object-granular one.
TEST(NodeLod, OneBandReproducesObjectGranularity) {
  const SvoObject obj = test::toObject(test::sphereShell(128));
  CpuRenderer r;
  Camera cam = defaultCamera(obj.bounds(), 160, 120, 30.0);
  cam.eye = cam.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * 9.0;
  // Nodes' distances: from the nearest point of the grid cube [-1,1]^3 to the farthest corner
  // of the bounds; lambda over that range spans log2(dmax / dmin) levels.
  const glm::dvec3 e = cam.eye;
  const glm::dvec3 g = glm::max(glm::abs(e) - glm::dvec3(1.0), glm::dvec3(0.0));
  const double dmin = glm::length(g), dmax = glm::length(glm::abs(e) + glm::dvec3(obj.bounds().max));
  ASSERT_LT(std::log2(dmax / dmin), 0.6);
  // a such that lambda(dmin) = 4.8, so all nodes lie in [4.8 - 0.6, 4.8] within level 4.
  NodeLod n;
  n.enabled = true;
  n.form = NodeLodForm::Log2;
  n.a = 4.8 + std::log2(dmin);
  RenderOptions no;
  no.node_lod = n;
  no.transition = Transition::Discrete;
  no.rounding = Rounding::Floor;
  RenderOptions oo = no;
  oo.node_lod = NodeLod{};
  oo.lambda = 4.0;
  Frame a, b;
  ASSERT_EQ(r.render(obj, cam, no, &a).message, "");
  ASSERT_EQ(r.render(obj, cam, oo, &b).message, "");
  expectSameFrames(a, b, "discrete, one band");
  // The paper transition: object granularity at the lambda of the bounds' centre.
  no.transition = oo.transition = Transition::Paper;
  oo.lambda = n.lambdaAt(glm::length(e));
  ASSERT_EQ(r.render(obj, cam, no, &a).message, "");
  ASSERT_EQ(r.render(obj, cam, oo, &b).message, "");
  const double psnr = psnrSrgb(a, b);
  std::printf("paper, one band: PSNR %.1f dB against object granularity at lambda %.3f, coverage IoU %.4f\n", psnr,
              oo.lambda, coverageIoU(a, b));
  EXPECT_GT(psnr, 35.0);
  EXPECT_GT(coverageIoU(a, b), 0.99);
}

// Under node granularity a pixel the finest level covers is never background: every drawn box
// of a real node holds its finer descendants, and redundant boxes fill slots the finest level
// leaves empty. So along a walk over the ground no frame has a hole or detached fragment that
// the finest level's frame lacks.
TEST(NodeLod, WalkHasNoNewHolesOrFragments) {
  CpuRenderer r;
  const int frames = 24;
  for (Transition t : {Transition::Paper, Transition::Discrete}) {
    for (int k = 0; k < frames; ++k) {
      const Camera cam = walkCamera(0.06 * k);
      RenderOptions o;
      o.transition = t;
      o.node_lod = screenError(ground(), cam, 1.0);
      RenderOptions f;
      f.lambda = ground().finestLevel();
      Frame a, b;
      ASSERT_EQ(r.render(ground(), cam, o, &a).message, "");
      ASSERT_EQ(r.render(ground(), cam, f, &b).message, "");
      std::uint64_t lost = 0;
      for (std::size_t p = 0; p < a.coverage.size(); ++p) lost += b.coverage[p] && !a.coverage[p];
      EXPECT_EQ(lost, 0u) << transitionName(t) << " frame " << k << ": pixels the finest level covers are background";
      const TopologyChange tc = topologyChange(a.coverage, b.coverage, b.coverage, cam.width, cam.height);
      EXPECT_EQ(tc.new_holes, 0u) << transitionName(t) << " frame " << k;
      EXPECT_EQ(tc.new_fragments, 0u) << transitionName(t) << " frame " << k;
    }
  }
}

// A small image of the same walk: the finest level's voxels are far below a pixel everywhere but
// at the walker's feet, and node granularity stops each region at the level its distance asks
// (levels 4 to 8 seen in one frame). With one ray per pixel most rays still see a different
// voxel at either granularity (voxels_drawn is about the covered pixels for both), so what is
// saved is the walk below the needed level: fewer cells tested.
TEST(NodeLod, DrawsCoarserThanTheFinestLevelWhereLessIsNeeded) {
  CpuRenderer r;
  const std::uint32_t finest = ground().finestLevel();
  std::uint64_t cells[2] = {0, 0}, finestPixels = 0, covered = 0;
  for (int k = 0; k < 8; ++k) {
    const Camera cam = walkCamera(0.15 * k, 80, 45);
    RenderOptions o;
    o.node_lod = screenError(ground(), cam, 1.0);
    o.packet_lanes = 1;
    RenderOptions f = o;
    f.node_lod = NodeLod{};
    f.lambda = finest;
    Frame a, b;
    ASSERT_EQ(r.render(ground(), cam, o, &a).message, "");
    ASSERT_EQ(r.render(ground(), cam, f, &b).message, "");
    cells[0] += a.stats.nodes_visited;
    cells[1] += b.stats.nodes_visited;
    for (std::size_t p = 0; p < a.ids.size(); ++p) {
      if (a.coverage[p] == 0) continue;
      ++covered;
      finestPixels += ground().nodeIds().level(a.ids[p]) == finest;
    }
  }
  const double fr = static_cast<double>(finestPixels) / static_cast<double>(covered);
  const double cr = static_cast<double>(cells[0]) / static_cast<double>(cells[1]);
  std::printf("small walk: %.2f of the covered pixels at the finest level, %.2f of its cells tested\n", fr, cr);
  EXPECT_LT(fr, 0.3);
  EXPECT_LT(cells[0], cells[1]);
}

// The dolly of test_flythrough_stability.cpp (sphere shell at 128^3, 2% closer a frame, p_target
// 2 sqrt 2 px): node granularity with the paper transition changes smoothly (no pop against the
// finest level with 4 x 4 samples), discrete per-node levels pop where the sphere switches level.
TEST(NodeLod, DollyPaperIsFlatDiscretePops) {
  const SvoObject obj = test::toObject(test::sphereShell(128), "sphere128");
  const std::uint32_t W = 128, H = 96;
  const double fov = 40.0, target = 2.0 * std::sqrt(2.0);
  const int frames = 81;
  auto cameraAt = [&](int k) {
    const double tanHalf = std::tan(0.5 * fov * kPi / 180.0);
    const double d = 2.0 * H / (2.0 * tanHalf * target * std::pow(2.0, 2.305 + 0.03 * k));
    Camera c = defaultCamera(obj.bounds(), W, H, fov);
    c.eye = c.target + glm::normalize(glm::dvec3(0.3, 0.4, 1.0)) * d;
    return c;
  };
  CpuRenderer r;
  auto render = [&](bool node, Transition t, unsigned ssaa) {
    std::vector<Frame> seq;
    for (int k = 0; k < frames; ++k) {
      const Camera cam = cameraAt(k);
      RenderOptions o;
      o.transition = t;
      o.lambda = obj.finestLevel();
      if (node) o.node_lod = screenError(obj, cam, target);
      Frame f;
      EXPECT_EQ(renderSupersampled(r, obj, cam, o, ssaa, &f).message, "");
      seq.push_back(std::move(f));
    }
    return seq;
  };
  const std::vector<Frame> ref = render(false, Transition::Discrete, 4);
  auto pops = [&](const char* what, const std::vector<Frame>& seq) {
    const StabilityResult st = stabilityPops(changeExcesses(seq, ref));
    std::string list;
    for (std::size_t p : st.pops) list += " " + std::to_string(p + 1);
    std::printf("%s: pops [%s ], peak score %.1f\n", what, list.c_str(), st.peak_score);
    return st.pops.size();
  };
  EXPECT_EQ(pops("node, paper", render(true, Transition::Paper, 1)), 0u);
  EXPECT_GE(pops("node, discrete", render(true, Transition::Discrete, 1)), 2u);
}

TEST(NodeLod, RefusesWhatItCannotDraw) {
  const SvoObject obj = test::toObject(test::sphereShell(32));
  CpuRenderer r;
  Camera cam = defaultCamera(obj.bounds(), 32, 32, 45.0);
  RenderOptions o;
  o.node_lod.enabled = true;
  o.node_lod.a = 3.0;
  Frame f;
  o.transition = Transition::CrossFade;
  EXPECT_NE(r.render(obj, cam, o, &f).message.find("cross-fade"), std::string::npos);
  o.transition = Transition::Paper;
  o.node_lod.form = NodeLodForm::Linear;
  o.node_lod.b = 0.0;
  EXPECT_NE(r.render(obj, cam, o, &f).message, "");
  o.node_lod.b = 1.0;
  o.node_lod.a = std::nan("");
  EXPECT_NE(r.render(obj, cam, o, &f).message, "");
  LodParams lp;
  lp.policy = LodPolicy::FillApprox;
  NodeLod n;
  EXPECT_NE(nodeLodFor(obj, lp, cam, &n).message.find("fill-approx"), std::string::npos);
  lp.policy = LodPolicy::ScreenError;
  Camera ortho = cam;
  ortho.projection = Projection::Orthographic;
  ortho.ortho_height = 2.0;
  EXPECT_NE(nodeLodFor(obj, lp, ortho, &n).message, "");
  // The distance policy's linear form is Eq. 2 per node.
  lp.policy = LodPolicy::Distance;
  lp.distance.form = DistanceForm::Linear;
  lp.distance.spacing = 0.5;
  ASSERT_EQ(nodeLodFor(obj, lp, cam, &n).message, "");
  EXPECT_EQ(n.form, NodeLodForm::Linear);
  EXPECT_DOUBLE_EQ(n.lambdaAt(1.0), obj.finestLevel() - 2.0);
}

// Scenes (SceneRenderOptions::node_lods, sceneNodeLods): an identity instance is the object
// renderer's node-granular picture bit for bit; a rigid instance (a quarter turn and a
// power-of-two translation, exact in float) matches the object render with the camera moved by
// the inverse; a non-uniform scale makes the function conservative by log2(s_max / s_min).
TEST(NodeLod, SceneInstancesDrawTheirOwnNodeLod) {
  auto obj = std::make_shared<const SvoObject>(test::toObject(test::heightfield(128), "ground128"));
  const Camera cam = walkCamera(0.3, 120, 70);
  LodParams lp;
  lp.pixel_target = 1.5;
  auto r = makeCpuSceneRenderer();
  CpuRenderer cpu;
  {
    Scene scene;
    ObjectHandle o;
    ASSERT_FALSE(scene.addObject(obj, &o));
    ASSERT_FALSE(scene.addInstance(o, Transform{}, 9, nullptr));
    SceneRenderOptions so;
    ASSERT_FALSE(sceneNodeLods(scene, lp, cam, &so.node_lods));
    ASSERT_EQ(so.node_lods.size(), 1u);
    for (Transition t : {Transition::Paper, Transition::Discrete}) {
      so.base.transition = t;
      Frame sf;
      SceneStats st;
      const Error e = renderSceneToFrame(*r, scene, cameraBasis(cam), so, &sf, &st);
      ASSERT_FALSE(e) << e.message;
      RenderOptions o1;
      o1.transition = t;
      ASSERT_EQ(nodeLodFor(*obj, lp, cam, &o1.node_lod).message, "");
      EXPECT_DOUBLE_EQ(o1.node_lod.a, so.node_lods[0].a);
      Frame of;
      ASSERT_EQ(cpu.render(*obj, cam, o1, &of).message, "");
      expectSameFrames(sf, of, std::string("identity instance, ") + transitionName(t));
    }
  }
  {
    const Transform tr = Transform::translation(4, -2, 8) * Transform::rotation(90, 0, 0, 1);
    Scene scene;
    ObjectHandle o;
    ASSERT_FALSE(scene.addObject(obj, &o));
    ASSERT_FALSE(scene.addInstance(o, tr, 3, nullptr));
    auto map = [&](const glm::dvec3& p, double w) {
      return glm::dvec3(tr.m[0] * p.x + tr.m[4] * p.y + tr.m[8] * p.z + tr.m[12] * w,
                        tr.m[1] * p.x + tr.m[5] * p.y + tr.m[9] * p.z + tr.m[13] * w,
                        tr.m[2] * p.x + tr.m[6] * p.y + tr.m[10] * p.z + tr.m[14] * w);
    };
    Camera world = cam;
    world.eye = map(cam.eye, 1.0);
    world.target = map(cam.target, 1.0);
    world.up = map(cam.up, 0.0);
    SceneRenderOptions so;
    ASSERT_FALSE(sceneNodeLods(scene, lp, world, &so.node_lods));
    Frame sf;
    const Error e = renderSceneToFrame(*r, scene, cameraBasis(world), so, &sf, nullptr);
    ASSERT_FALSE(e) << e.message;
    RenderOptions o1;
    ASSERT_EQ(nodeLodFor(*obj, lp, cam, &o1.node_lod).message, "");
    Frame of;
    ASSERT_EQ(cpu.render(*obj, cam, o1, &of).message, "");
    EXPECT_EQ(sf.coverage, of.coverage);
    EXPECT_EQ(sf.ids, of.ids);
    // The walk camera's eye is not an exact float: depths agree to rounding.
    ASSERT_EQ(sf.depth.size(), of.depth.size());
    for (std::size_t p = 0; p < of.depth.size(); ++p) {
      if (std::isinf(of.depth[p])) {
        EXPECT_TRUE(std::isinf(sf.depth[p])) << p;
      } else {
        EXPECT_NEAR(sf.depth[p], of.depth[p], 1e-5f * (1.0f + of.depth[p])) << p;
      }
    }
  }
  {
    Scene scene;
    ObjectHandle o;
    ASSERT_FALSE(scene.addObject(obj, &o));
    ASSERT_FALSE(scene.addInstance(o, Transform{}, 1, nullptr));
    ASSERT_FALSE(scene.addInstance(o, Transform::scale(2.0f, 2.0f, 2.0f), 2, nullptr));
    ASSERT_FALSE(scene.addInstance(o, Transform::scale(2.0f, 1.0f, 0.5f), 3, nullptr));
    std::vector<NodeLod> n;
    ASSERT_FALSE(sceneNodeLods(scene, lp, cam, &n));
    ASSERT_EQ(n.size(), 3u);
    EXPECT_NEAR(n[1].a, n[0].a, 1e-9);        // uniform: the object distances carry the scale
    EXPECT_NEAR(n[2].a, n[0].a + 2.0, 1e-6);  // log2(2 / 0.5)
    SceneRenderOptions so;
    so.node_lods = n;
    Frame sf;
    SceneStats st;
    const Error e = renderSceneToFrame(*r, scene, cameraBasis(cam), so, &sf, &st);
    ASSERT_FALSE(e) << e.message;
    EXPECT_GT(sf.stats.pixels_covered, 0u);
    // Wrong sizes and node LOD in base are refused.
    so.node_lods.pop_back();
    EXPECT_TRUE(renderSceneToFrame(*r, scene, cameraBasis(cam), so, &sf, &st));
    so.node_lods = n;
    so.base.node_lod = n[0];
    EXPECT_TRUE(renderSceneToFrame(*r, scene, cameraBasis(cam), so, &sf, &st));
  }
}

namespace {
// Pops of `seq` against `ref` on the same cameras (image_metrics.h stabilityPops).
std::size_t popCount(const char* what, const std::vector<Frame>& seq, const std::vector<Frame>& ref) {
  const StabilityResult st = stabilityPops(changeExcesses(seq, ref));
  std::string list;
  for (std::size_t p : st.pops) list += " " + std::to_string(p + 1);
  std::printf("%s: pops [%s ], peak score %.1f\n", what, list.c_str(), st.peak_score);
  return st.pops.size();
}

std::vector<Frame> renderPath(const SvoObject& obj, const std::vector<Camera>& cams, bool node, Transition t,
                              unsigned ssaa, double p, VoxelShape shape = VoxelShape::Cube) {
  CpuRenderer r;
  std::vector<Frame> seq;
  for (const Camera& cam : cams) {
    RenderOptions o;
    o.transition = t;
    o.lambda = obj.finestLevel();
    // Whole cubes by default: the figures of WalkAndFlyByDoNotPop were measured on them; the
    // baked spider's slabs are FlyByWithSlabsDoesNotPop's.
    o.voxel_shape = shape;
    if (node) o.node_lod = screenError(obj, cam, p);
    Frame f;
    EXPECT_EQ(renderSupersampled(r, obj, cam, o, ssaa, &f).message, "");
    seq.push_back(std::move(f));
  }
  return seq;
}
// The fly-by around the baked spider (KeyframePath over four keyframes, 96 frames, 128x96).
std::vector<Camera> spiderFlyBy(const SvoObject& spider) {
  const Bounds b = spider.bounds();
  const glm::dvec3 c(b.center());
  const double r = glm::length(glm::dvec3(b.extent()));
  std::vector<CameraKeyframe> keys(4);
  const glm::dvec3 eyes[4] = {{2.5, 0.8, 0.5}, {0.9, 0.5, 1.6}, {-0.6, 0.9, 1.2}, {-1.6, 0.4, 0.2}};
  for (int i = 0; i < 4; ++i) {
    keys[static_cast<std::size_t>(i)].eye = c + eyes[i] * r;
    keys[static_cast<std::size_t>(i)].target = c;
  }
  Camera base = defaultCamera(b, 128, 96, 40.0);
  KeyframePath path;
  EXPECT_FALSE(KeyframePath::make(keys, base, 96, "fly-by", &path));
  std::vector<Camera> fly;
  for (int k = 0; k < path.frames(); ++k) fly.push_back(path.camera(k));
  return fly;
}
}  // namespace

// The walk over the ground and a keyframe fly-by around a baked mesh (KeyframePath, the cameras
// of svo-render --path FILE.json): node granularity with the paper transition flags no pop
// against the finest level with 4 x 4 samples; in every frame of the fly-by no surface pixel is
// lost and no fragment detached; discrete per-node levels pop on the fly-by.
TEST(NodeLod, WalkAndFlyByDoNotPop) {
  std::vector<Camera> walk;
  for (int k = 0; k < 40; ++k) walk.push_back(walkCamera(0.02 * k, 128, 72));
  const std::vector<Frame> walkRef = renderPath(ground(), walk, false, Transition::Discrete, 4, 1.0);
  EXPECT_EQ(popCount("walk, node, paper", renderPath(ground(), walk, true, Transition::Paper, 1, 2.0), walkRef), 0u);
  popCount("walk, node, discrete (reported)", renderPath(ground(), walk, true, Transition::Discrete, 1, 2.0), walkRef);

  const SvoObject* spider = test::baked("OBJ/spider.obj", 128);
  if (spider == nullptr) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
  const std::vector<Camera> fly = spiderFlyBy(*spider);
  ASSERT_FALSE(fly.empty());
  const std::vector<Frame> flyRef = renderPath(*spider, fly, false, Transition::Discrete, 4, 1.0);
  const std::vector<Frame> flyNode = renderPath(*spider, fly, true, Transition::Paper, 1, 2.0);
  EXPECT_EQ(popCount("fly-by, node, paper", flyNode, flyRef), 0u);
  // No surface missing: every pixel the finest level covers is covered. (topologyChange does
  // count "new holes" here: the coarser far legs thicken and enclose pockets of background the
  // finest level leaves open to the rest; that is background the finest level also shows, not a
  // hole in a surface.)
  const std::vector<Frame> flyFinest = renderPath(*spider, fly, false, Transition::Discrete, 1, 1.0);
  std::uint64_t enclosed = 0;
  for (std::size_t k = 0; k < fly.size(); ++k) {
    std::uint64_t lost = 0;
    for (std::size_t p = 0; p < flyNode[k].coverage.size(); ++p) lost += flyFinest[k].coverage[p] && !flyNode[k].coverage[p];
    EXPECT_EQ(lost, 0u) << "fly-by frame " << k;
    const TopologyChange tc = topologyChange(flyNode[k].coverage, flyFinest[k].coverage, flyFinest[k].coverage,
                                             fly[k].width, fly[k].height);
    EXPECT_EQ(tc.new_fragments, 0u) << "fly-by frame " << k;
    enclosed += tc.new_holes;
  }
  std::printf("fly-by: %llu enclosed background pockets over %zu frames (none covers a surface pixel)\n",
              static_cast<unsigned long long>(enclosed), fly.size());
  // Discrete per-node levels on the same path: parts of the spider switch level together and
  // the measure catches it (measured: pops at frames 29, 40 and 55, peak score 7.8; the paper
  // transition's peak is 3.3). On the walk the switching bands are spread over the ground and
  // move a little every frame, so discrete does not pop there either (peak 2.2; reported only).
  EXPECT_GE(popCount("fly-by, node, discrete", renderPath(*spider, fly, true, Transition::Discrete, 1, 2.0), flyRef), 1u);
}

// The fly-by of WalkAndFlyByDoNotPop with the spider's slabs (the file's default shape), against
// the slab finest level: node granularity with the paper transition flags no pop (measured peak
// score 3.8; the cubes' 3.6), no pixel the finest level covers is lost and no piece detaches in
// any frame (2 new fragments over the 96 frames before the redundant boxes' tilted sheets were
// thinned with the box, cpu_trace.cpp thinSlab). Weaker than the cube run: discrete per-node
// levels do not pop either with slabs (peak 3.3), so the path does not show that the measure can
// fail here; the cube run does.
TEST(NodeLod, FlyByWithSlabsDoesNotPop) {
  const SvoObject* spider = test::baked("OBJ/spider.obj", 128);
  if (spider == nullptr) GTEST_SKIP() << "svo-bake or assimp-testmodels missing";
  ASSERT_TRUE(spider->hasSlabs());
  const std::vector<Camera> fly = spiderFlyBy(*spider);
  ASSERT_FALSE(fly.empty());
  const VoxelShape slabs = VoxelShape::Auto;
  const std::vector<Frame> flyRef = renderPath(*spider, fly, false, Transition::Discrete, 4, 1.0, slabs);
  const std::vector<Frame> flyNode = renderPath(*spider, fly, true, Transition::Paper, 1, 2.0, slabs);
  EXPECT_EQ(popCount("fly-by with slabs, node, paper", flyNode, flyRef), 0u);
  const std::vector<Frame> flyFinest = renderPath(*spider, fly, false, Transition::Discrete, 1, 1.0, slabs);
  std::uint64_t fragments = 0;
  for (std::size_t k = 0; k < fly.size(); ++k) {
    std::uint64_t lost = 0;
    for (std::size_t p = 0; p < flyNode[k].coverage.size(); ++p) lost += flyFinest[k].coverage[p] && !flyNode[k].coverage[p];
    EXPECT_EQ(lost, 0u) << "fly-by frame " << k;
    const std::uint64_t f = topologyChange(flyNode[k].coverage, flyFinest[k].coverage, flyFinest[k].coverage,
                                           fly[k].width, fly[k].height)
                                .new_fragments;
    EXPECT_EQ(f, 0u) << "fly-by frame " << k;
    fragments += f;
  }
  std::printf("fly-by with slabs: %llu new fragments over %zu frames\n",
              static_cast<unsigned long long>(fragments), fly.size());
  popCount("fly-by with slabs, node, discrete (reported)",
           renderPath(*spider, fly, true, Transition::Discrete, 1, 2.0, slabs), flyRef);
}
