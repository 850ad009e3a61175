// Voxel shape: slabs (renderer.h VoxelShape; docs/GL.md "Voxel shape") in the GL backend,
// against the CPU tracers that draw them (tests/runtime/test_slabs.cpp):
//  - the compute ray caster on hand-built trees whose every node has a slab byte (spread over
//    offsets, thicknesses and whole cubes) and on a mesh baked with slabs (svo-bake's default
//    shape): PipelinesMatchCpu's bounds at the transition's end points (w = 0 and w just under
//    1), mid-transition, discrete and the root alone, and under node granularity; the images
//    are asserted to differ from the cube images, so the test fails if the slabs are ignored;
//  - voxel_shape cube on a slab file draws the cubes (the CPU's cube image);
//  - the raster pipeline (the same cut per fragment: docs/GL.md says where it can differ)
//    against the CPU on the baked mesh at the finest level and mid-transition: coverage IoU and
//    differing pixels within the measured bound;
//  - the GL SceneRenderer (makeGlSceneRenderer: the raster impostor per instance) against the
//    CPU scene renderer on a scene whose objects have slabs.
#include "baked_models.h"
#include "gl_test_util.h"
#include "svo/format/slab.h"
#include "svo/runtime/gl/gl_scene_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/lod.h"
#include "svo/runtime/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

using namespace svo;
using namespace svo::runtime;
using svo::runtime::gl::Pipeline;

namespace {

constexpr std::uint32_t kW = 128, kH = 96;
const glm::dvec3 kViews[] = {{0.3, 0.4, 1.0}, {-0.8, 0.2, 0.5}};

// Every node of `t` gets a slab byte from a hash of (seed, level, index): one in eight the
// whole cube, the others a thickness h of 1/32 .. 1/2 at an offset within +-0.2 cell of the
// centre (so most cut through the cell and something is left to see). Not the surface's shape:
// the GL images are compared with the CPU's on the same bytes.
format::Tree withSlabs(format::Tree t, std::uint32_t seed) {
  for (std::size_t l = 0; l < t.levels.size(); ++l) {
    format::LevelData& lv = t.levels[l];
    lv.slabs.resize(lv.nodeCount());
    for (std::size_t i = 0; i < lv.nodeCount(); ++i) {
      std::uint32_t h = seed * 0x9E3779B9u ^ static_cast<std::uint32_t>(l * 0x85EBCA6Bu + i * 0xC2B2AE35u);
      h ^= h >> 15;
      h *= 0x2C1B3C6Du;
      h ^= h >> 12;
      const unsigned hq = 2u + (h & 7u) % 5u;  // 2..6
      const unsigned oq = 12u + ((h >> 3) & 7u);  // 12..19: offsets -0.2 .. 0.2
      lv.slabs[i] = ((h >> 8) & 7u) == 0 ? format::kSlabFull : static_cast<std::uint8_t>((oq << 3) | hq);
    }
  }
  return t;
}

struct SlabShape {
  const char* name;
  SvoObject obj;
};
std::vector<SlabShape>& slabShapes() {
  static std::vector<SlabShape> s = [] {
    std::vector<SlabShape> v;
    v.push_back({"sphere", test::toObject(withSlabs(test::sphereShell(32), 1), "sphere-slabs")});
    v.push_back({"box", test::toObject(withSlabs(test::solidBox(32), 2), "box-slabs")});
    v.push_back({"plate", test::toObject(withSlabs(test::tiltedPlate(32), 3), "plate-slabs")});
    // And slabs fitted to the surface (test::addSlabs): a sphere of radius 0.8.
    format::Tree fit = test::sphereShell(32);
    test::addSlabs(&fit, test::Surface{[](const glm::dvec3& x) {
                                         const double l = glm::length(x);
                                         return l > 0 ? x * (0.8 / l) : glm::dvec3(0.8, 0, 0);
                                       },
                                       [](const glm::dvec3& x) { return glm::length(x) - 0.8; }});
    v.push_back({"sphere-fit", test::toObject(fit, "sphere-fit")});
    return v;
  }();
  return s;
}

struct Cmp {
  double psnr = 0.0;
  std::uint64_t pixels_differ = 0, coverage_differ = 0, covered_union = 0, both = 0, id_differ = 0,
                depth_differ = 0;
  double iou() const {
    return covered_union == 0 ? 1.0
                              : static_cast<double>(covered_union - coverage_differ) / static_cast<double>(covered_union);
  }
  bool identical() const { return pixels_differ == 0 && coverage_differ == 0 && id_differ == 0 && depth_differ == 0; }
};
Cmp compare(const Frame& ref, const Frame& f) {
  Cmp c;
  c.psnr = psnrSrgb(ref, f);
  const PixelDiff pd = comparePixels(ref, f, 0);
  c.pixels_differ = pd.pixels_differ;
  c.coverage_differ = pd.coverage_differ;
  c.covered_union = pd.covered_union;
  for (std::size_t i = 0; i < f.coverage.size(); ++i) {
    if (!f.coverage[i] || !ref.coverage[i]) continue;
    ++c.both;
    if (f.ids[i] != ref.ids[i]) ++c.id_differ;
    if (std::fabs(f.depth[i] - ref.depth[i]) > 1e-4f * std::max(1.0f, ref.depth[i])) ++c.depth_differ;
  }
  return c;
}
// PipelinesMatchCpu's bounds (test_gl_render.cpp): PSNR >= 40 dB, coverage on <= 0.5% of the
// pixels, ids and depth on >= 99.5% of the pixels both cover.
void expectClose(const Cmp& c, const std::string& what) {
  const double n = static_cast<double>(kW) * kH;
  EXPECT_GE(c.psnr, 40.0) << what;
  EXPECT_LE(static_cast<double>(c.coverage_differ), 0.005 * n) << what;
  EXPECT_LE(static_cast<double>(c.id_differ), 0.005 * static_cast<double>(c.both)) << what;
  EXPECT_LE(static_cast<double>(c.depth_differ), 0.005 * static_cast<double>(c.both)) << what;
}

Frame render(Renderer& r, const SvoObject& obj, const Camera& cam, RenderOptions o) {
  Frame f;
  EXPECT_EQ(r.render(obj, cam, o, &f).message, "") << r.name();
  return f;
}

}  // namespace

// The compute ray caster on the hand-built slab trees: every lambda the transition tests use,
// w = 0 and w = 1 - 1e-5 included, paper, center and discrete, two views; the root alone.
TEST(GlSlabs, ComputeMatchesCpuOnHandBuiltTrees) {
  SVO_GL_OR_SKIP(gl);
  gl->setPipeline(Pipeline::Compute);
  CpuRenderer cpu;
  int identical = 0, total = 0;
  std::uint64_t slabVsCube = 0;
  for (SlabShape& s : slabShapes()) {
    ASSERT_TRUE(s.obj.hasSlabs()) << s.name;
    for (const glm::dvec3& dir : kViews) {
      const Camera cam = test::viewOf(s.obj, kW, kH, dir);
      for (double lambda : {0.0, 1.0, 2.3, 3.0, 3.5, 3.99999, 4.75, 5.0}) {
        for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
          RenderOptions o;
          o.lambda = lambda;
          o.transition = t;
          const Frame ref = render(cpu, s.obj, cam, o);
          RenderOptions oneRay = o;
          oneRay.packet_lanes = 1;
          oneRay.start_node = false;  // the GL caster walks every ray from the root
          const Frame refOneRay = render(cpu, s.obj, cam, oneRay);
          const Frame f = render(*gl, s.obj, cam, o);
          const std::string what = std::string(s.name) + " lambda=" + std::to_string(lambda) + " " + transitionName(t);
          const Cmp c = compare(ref, f);
          if (lambda >= 1.0) {
            ASSERT_GT(c.covered_union, 300u) << what;
          }
          expectClose(c, what);
          EXPECT_EQ(f.stats.drawn_level, ref.stats.drawn_level) << what;
          EXPECT_NEAR(static_cast<double>(f.stats.voxels_drawn), static_cast<double>(ref.stats.voxels_drawn),
                      0.02 * static_cast<double>(ref.stats.voxels_drawn) + 2.0)
              << what;
          EXPECT_NEAR(static_cast<double>(f.stats.nodes_visited), static_cast<double>(refOneRay.stats.nodes_visited),
                      0.01 * static_cast<double>(refOneRay.stats.nodes_visited))
              << what;
          ++total;
          if (c.identical()) ++identical;
          RenderOptions cube = o;
          cube.voxel_shape = VoxelShape::Cube;
          slabVsCube += compare(render(cpu, s.obj, cam, cube), ref).coverage_differ;
        }
      }
    }
  }
  std::printf("GL compute vs CPU with slabs: %d of %d images identical (colour, coverage, ids, depth); "
              "%llu pixels change coverage between cubes and slabs\n",
              identical, total, static_cast<unsigned long long>(slabVsCube));
  EXPECT_GT(slabVsCube, 1000u);  // the slabs cut visibly: the comparison above is not of cubes
}

// voxel_shape cube on a slab file draws the cubes: the CPU's cube image, not the slab image.
TEST(GlSlabs, CubeModeDrawsCubes) {
  SVO_GL_OR_SKIP(gl);
  CpuRenderer cpu;
  SlabShape& s = slabShapes()[0];
  const Camera cam = test::viewOf(s.obj, kW, kH, kViews[0]);
  RenderOptions o;
  o.lambda = 4.4;
  o.voxel_shape = VoxelShape::Cube;
  const Frame ref = render(cpu, s.obj, cam, o);
  RenderOptions slab = o;
  slab.voxel_shape = VoxelShape::Auto;
  const Frame slabRef = render(cpu, s.obj, cam, slab);
  for (Pipeline p : {Pipeline::Compute, Pipeline::Raster}) {
    gl->setPipeline(p);
    const Frame f = render(*gl, s.obj, cam, o);
    expectClose(compare(ref, f), gl->name());
    EXPECT_GT(compare(slabRef, f).coverage_differ, 100u) << gl->name();  // measured 144
  }
  gl->setPipeline(Pipeline::Compute);
}

// Node granularity with slabs: the screen-error function at two pixel targets and distances,
// paper, center and discrete, each node cut by its own w's blend.
TEST(GlSlabs, NodeGranularityMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  gl->setPipeline(Pipeline::Compute);
  CpuRenderer cpu;
  int identical = 0, total = 0;
  for (SlabShape& s : slabShapes()) {
    for (double scale : {1.0, 0.45}) {
      Camera cam = test::viewOf(s.obj, kW, kH, kViews[1]);
      cam.eye = cam.target + (cam.eye - cam.target) * scale;
      for (double px : {1.0, 3.0}) {
        LodParams lp;
        lp.policy = LodPolicy::ScreenError;
        lp.pixel_target = px;
        NodeLod fn;
        ASSERT_EQ(nodeLodFor(s.obj, lp, cam, &fn).message, "");
        for (Transition t : {Transition::Paper, Transition::Center, Transition::Discrete}) {
          RenderOptions o;
          o.node_lod = fn;
          o.transition = t;
          const Frame ref = render(cpu, s.obj, cam, o);
          const Frame f = render(*gl, s.obj, cam, o);
          const std::string what = std::string(s.name) + " scale=" + std::to_string(scale) +
                                   " px=" + std::to_string(px) + " " + transitionName(t);
          const Cmp c = compare(ref, f);
          ASSERT_GT(c.covered_union, 300u) << what;
          expectClose(c, what);
          EXPECT_EQ(f.stats.drawn_level, ref.stats.drawn_level) << what;
          EXPECT_EQ(f.stats.pixels_covered, ref.stats.pixels_covered) << what;
          ++total;
          if (c.identical()) ++identical;
        }
      }
    }
  }
  std::printf("GL compute vs CPU with slabs, node granularity: %d of %d images identical\n", identical, total);
}

// A mesh baked with slabs (svo-bake's default shape): the compute ray caster against the CPU
// at the finest level, mid-transition and the end points, and node granularity; the raster
// pipeline's coverage and pixels against the CPU at the finest level and mid-transition.
TEST(GlSlabs, BakedMeshBothPipelines) {
  SVO_GL_OR_SKIP(gl);
  const SvoObject* obj = test::baked("OBJ/spider.obj", 64);
  if (obj == nullptr) GTEST_SKIP() << "svo-bake or the assimp models are missing";
  ASSERT_TRUE(obj->hasSlabs());
  CpuRenderer cpu;
  const double finest = obj->finestLevel();
  const Camera cam = test::viewOf(*obj, 160, 120, glm::dvec3(0.4, 0.5, 1.0));
  const double n = 160.0 * 120.0;
  int identical = 0, total = 0;
  for (double lambda : {finest, finest - 0.5, finest - 1.0, finest - 1e-5, finest - 1.7}) {
    for (Transition t : {Transition::Paper, Transition::Center}) {
      RenderOptions o;
      o.lambda = lambda;
      o.transition = t;
      const Frame ref = render(cpu, *obj, cam, o);
      const std::string what = "spider lambda=" + std::to_string(lambda) + " " + transitionName(t);
      gl->setPipeline(Pipeline::Compute);
      const Cmp c = compare(ref, render(*gl, *obj, cam, o));
      ASSERT_GT(c.covered_union, 2000u) << what;
      EXPECT_GE(c.psnr, 40.0) << what;
      EXPECT_LE(static_cast<double>(c.coverage_differ), 0.005 * n) << what;
      ++total;
      if (c.identical()) ++identical;
      if (t == Transition::Paper && (lambda == finest || lambda == finest - 0.5)) {
        gl->setPipeline(Pipeline::Raster);
        const Cmp r = compare(ref, render(*gl, *obj, cam, o));
        std::printf("raster vs CPU with slabs, %s: IoU %.5f, %llu pixels differ in coverage, %llu in colour "
                    "(of %llu covered), PSNR %.1f dB\n",
                    what.c_str(), r.iou(), static_cast<unsigned long long>(r.coverage_differ),
                    static_cast<unsigned long long>(r.pixels_differ), static_cast<unsigned long long>(r.covered_union),
                    r.psnr);
        // The measured bound (docs/GL.md "Voxel shape"): on llvmpipe 0 and 0; the rounding of a
        // directly computed box interval against the halved one can move a pixel on a graze.
        EXPECT_GE(r.iou(), 0.999) << what;
        EXPECT_LE(static_cast<double>(r.pixels_differ), 0.002 * n) << what;
      }
    }
  }
  gl->setPipeline(Pipeline::Compute);
  LodParams lp;
  lp.policy = LodPolicy::ScreenError;
  lp.pixel_target = 2.0;
  RenderOptions o;
  ASSERT_EQ(nodeLodFor(*obj, lp, cam, &o.node_lod).message, "");
  const Cmp c = compare(render(cpu, *obj, cam, o), render(*gl, *obj, cam, o));
  EXPECT_GE(c.psnr, 40.0);
  EXPECT_LE(static_cast<double>(c.coverage_differ), 0.005 * n);
  std::printf("baked spider 64^3 with slabs: compute %d of %d images identical to the CPU's; node granularity %s\n",
              identical, total, c.identical() ? "identical" : "close");
  // The slab buffer is counted with the object's memory.
  EXPECT_GE(gl->memory(*obj).shape, obj->level(obj->finestLevel()).node_count);
}

// The GL SceneRenderer (the raster impostor per instance) draws the slabs: the CPU scene
// renderer's frame on a scene of two slab objects in four instances (rotated, scaled, mirrored),
// finest discrete and mid-transition.
TEST(GlSlabs, SceneRendererMatchesCpu) {
  SVO_GL_OR_SKIP(gl);
  gl::GlSceneRendererOptions go;
  std::string why;
  go.context = test::testContextOptions(&why);
  go.scene.check_errors = true;
  Error e;
  std::unique_ptr<SceneRenderer> glScene = gl::makeGlSceneRenderer(go, &e);
  ASSERT_TRUE(glScene) << e.message;
  std::unique_ptr<SceneRenderer> cpuScene = makeCpuSceneRenderer();
  Scene scene;
  auto box = std::make_shared<const SvoObject>(test::toObject(withSlabs(test::solidBox(32), 7), "box-slabs"));
  auto sphere = std::make_shared<const SvoObject>(test::toObject(withSlabs(test::sphereShell(32), 8), "sphere-slabs"));
  ObjectHandle ob = kInvalidHandle, os = kInvalidHandle;
  ASSERT_TRUE(scene.addObject(box, &ob).ok());
  ASSERT_TRUE(scene.addObject(sphere, &os).ok());
  const std::pair<ObjectHandle, Transform> places[] = {
      {ob, Transform::translation(-0.9f, 0.2f, 0.0f) * Transform::rotation(25.0f, 0.0f, 1.0f, 0.0f) *
               Transform::scale(1.3f, 0.6f, 0.9f)},
      {os, Transform::translation(0.7f, 0.1f, 0.3f) * Transform::rotation(-30.0f, 0.6f, 0.8f, 0.0f)},
      {ob, Transform::translation(0.6f, -0.4f, -0.6f) * Transform::scale(-1.0f, 1.0f, 1.0f)},
      {os, Transform::translation(-0.2f, -0.5f, 0.5f) * Transform::scale(0.5f, 0.5f, 0.5f)},
  };
  std::uint32_t user = 1;
  for (const auto& p : places) {
    InstanceHandle h = kInvalidHandle;
    ASSERT_TRUE(scene.addInstance(p.first, p.second, user++, &h).ok());
  }
  Camera c;
  c.eye = {0.5, 1.4, 4.2};
  c.target = {0.0, 0.0, 0.0};
  c.fov_deg = 45.0;
  c.width = 160;
  c.height = 120;
  const CameraBasis view = cameraBasis(c);
  for (const auto& cs : {std::make_pair(5.0, Transition::Discrete), std::make_pair(3.6, Transition::Paper)}) {
    SceneRenderOptions o;
    o.base.lambda = cs.first;
    o.base.transition = cs.second;
    o.base.want_depth = true;
    o.base.want_ids = true;
    Frame gf, cf, cube;
    SceneStats st;
    ASSERT_TRUE(renderSceneToFrame(*glScene, scene, view, o, &gf, &st).ok());
    ASSERT_TRUE(renderSceneToFrame(*cpuScene, scene, view, o, &cf, &st).ok());
    SceneRenderOptions oc = o;
    oc.base.voxel_shape = VoxelShape::Cube;
    ASSERT_TRUE(renderSceneToFrame(*cpuScene, scene, view, oc, &cube, &st).ok());
    const Cmp d = compare(cf, gf);
    const std::uint64_t cubeDiff = compare(cf, cube).coverage_differ;
    std::printf("GL scene vs CPU scene with slabs, lambda %.1f %s: %llu covered, %llu coverage, %llu colour, "
                "%llu id differences (cubes vs slabs: %llu pixels)\n",
                cs.first, transitionName(cs.second), static_cast<unsigned long long>(d.covered_union),
                static_cast<unsigned long long>(d.coverage_differ), static_cast<unsigned long long>(d.pixels_differ),
                static_cast<unsigned long long>(d.id_differ), static_cast<unsigned long long>(cubeDiff));
    const double n = 160.0 * 120.0;
    EXPECT_GT(d.covered_union, 2000u);
    EXPECT_GT(cubeDiff, 100u);  // the scene's slabs change the image (measured 156, 481)
    EXPECT_LE(static_cast<double>(d.coverage_differ), 0.002 * n);
    EXPECT_LE(static_cast<double>(d.pixels_differ), 0.005 * n);
    EXPECT_LE(static_cast<double>(d.id_differ), 0.005 * static_cast<double>(d.both));
    EXPECT_LE(static_cast<double>(d.depth_differ), 0.005 * static_cast<double>(d.both));
  }
}
