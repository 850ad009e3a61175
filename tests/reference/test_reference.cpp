// The Embree mesh reference (svo/reference/reference.h): the pixel-centre convention, depth and
// shading on analytic cases with known answers, agreement with the CPU SVO renderer on baked
// analytic meshes, determinism, closest-point queries and errors.
#include "reference_test_util.h"

#include "svo/reference/reference.h"
#include "svo/runtime/cpu_renderer.h"
#include "svo/runtime/image_metrics.h"
#include "svo/runtime/shading.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <vector>

namespace svo::reference {
namespace {

using testutil::boxScene;
using testutil::sphereScene;
using runtime::coverageIoU;

// A quad in the plane z = 0 covering x in [x0, 2], y in [-2, 2], facing +z.
bake::Scene quadScene(float x0) {
  bake::Scene s;
  bake::MeshPart p;
  p.positions = {{x0, -2, 0}, {2, -2, 0}, {2, 2, 0}, {x0, 2, 0}};
  p.triangles = {{0, 1, 2}, {0, 2, 3}};
  s.parts.push_back(p);
  testutil::updateBounds(&s);
  return s;
}

TEST(MeshReference, PixelCentresDepthAndShadingOnAQuad) {
  // Eye at z = 1 looking down -z with a 90 degree fov on 8x8 pixels: pixel column x looks along
  // sx = (x + 0.5) / 4 - 1, so the quad edge at x = 0.3 covers columns 5..7 (sx = 0.375 ..), and
  // not column 4 (sx = 0.125). A corner convention (x / 4 - 1) would give columns 6..7 only.
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(quadScene(0.3f), &ref));
  runtime::Camera cam;
  cam.eye = {0, 0, 1};
  cam.target = {0, 0, 0};
  cam.fov_deg = 90.0;
  cam.width = cam.height = 8;
  runtime::Frame f;
  ASSERT_EQ(ref.render(cam, ReferenceOptions{}, &f).message, "");
  std::uint8_t lit[3];
  runtime::Shader(runtime::Shading{}, runtime::cameraBasis(cam)).shade(glm::vec3(1.0f), glm::vec3(0, 0, 1),
                                                                      glm::vec3(0, 0, -1), lit);
  for (std::uint32_t y = 0; y < 8; ++y) {
    for (std::uint32_t x = 0; x < 8; ++x) {
      const std::size_t p = y * 8 + x;
      const bool in = x >= 5;
      EXPECT_EQ(f.coverage[p], in ? 1 : 0) << x << "," << y;
      if (in) {
        EXPECT_NEAR(f.depth[p], 1.0f, 1e-6f) << "linear depth along the view axis";
        for (int c = 0; c < 3; ++c) EXPECT_EQ(f.color[3 * p + c], lit[c]);
        EXPECT_GE(f.ids[p], 1u);
      } else {
        EXPECT_TRUE(std::isinf(f.depth[p]));
        EXPECT_EQ(f.color[3 * p], 0);
        EXPECT_EQ(f.ids[p], 0u);
      }
    }
  }
  EXPECT_EQ(f.stats.pixels_covered, 24u);
  // White base colour, normal (0,0,1), default headlight (0,0.35,1) in camera space = world
  // normalize(0,0.35,1) for this camera: ambient 0.15 + 0.65 / sqrt(1.1225) = 0.7635 linear,
  // sRGB 0.8878 -> 226.
  EXPECT_EQ(lit[0], 226);
}

TEST(MeshReference, SameSilhouetteAsTheSvoOfACube) {
  // A cube [-1,1]^3 baked at 16^3 fills the grid's boundary shell, whose outer surface is the
  // cube itself (up to the few ulps makeGrid adds). Seen head-on from z = 1 + 1/0.7 with a 90
  // degree fov on 16x16 pixels, the front face's edges project to sx = +-0.7: pixel columns and
  // rows 2..13 (centres at +-0.6875) are covered, 1 and 14 (+-0.8125) are not, in both renderers.
  const bake::Scene cube = boxScene({-1, -1, -1}, {1, 1, 1});
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(cube, &ref));
  runtime::SvoObject obj;
  testutil::bakeToObject(cube, 16, &obj);
  runtime::Camera cam;
  cam.eye = {0, 0, 1.0 + 1.0 / 0.7};
  cam.target = {0, 0, 0};
  cam.fov_deg = 90.0;
  cam.width = cam.height = 16;
  runtime::Frame fm, fs;
  ASSERT_EQ(ref.render(cam, ReferenceOptions{}, &fm).message, "");
  runtime::RenderOptions ro;
  ro.lambda = obj.finestLevel();
  ro.transition = runtime::Transition::Discrete;
  ASSERT_EQ(runtime::CpuRenderer().render(obj, cam, ro, &fs).message, "");
  for (std::uint32_t y = 0; y < 16; ++y) {
    for (std::uint32_t x = 0; x < 16; ++x) {
      const std::size_t p = y * 16 + x;
      const bool in = x >= 2 && x <= 13 && y >= 2 && y <= 13;
      EXPECT_EQ(fm.coverage[p], in ? 1 : 0) << "mesh " << x << "," << y;
      EXPECT_EQ(fs.coverage[p], in ? 1 : 0) << "svo " << x << "," << y;
      if (in) {
        EXPECT_NEAR(fm.depth[p], 1.0 / 0.7, 1e-5);
        EXPECT_NEAR(fs.depth[p], fm.depth[p], 1e-4);
      }
    }
  }
  // The front face's voxels carry its normal (edge voxels may carry a side face's): the
  // face-interior pixels are identical bytes.
  for (std::uint32_t y = 4; y <= 11; ++y)
    for (std::uint32_t x = 4; x <= 11; ++x)
      for (int c = 0; c < 3; ++c) EXPECT_EQ(fm.color[3 * (y * 16 + x) + c], fs.color[3 * (y * 16 + x) + c]);
}

// Renders `scene` with Embree and its bake at `res` (finest level) from the front camera of the
// same bounds turned to an oblique view; returns IoU and PSNR.
void compareWithSvo(const bake::Scene& scene, std::uint32_t res, double* iou, double* psnr) {
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(scene, &ref));
  runtime::SvoObject obj;
  testutil::bakeToObject(scene, res, &obj);
  ASSERT_EQ(obj.bounds().min, ref.bounds().min);
  ASSERT_EQ(obj.bounds().max, ref.bounds().max);
  // The front view's target and distance (the setting the figures below were measured in).
  runtime::Camera cam = runtime::frontCamera(ref.bounds(), 160, 120);
  const glm::dvec3 axis = cam.eye - cam.target;
  cam.eye = cam.target + glm::length(axis) * glm::normalize(glm::dvec3(0.5, 0.4, 1.0));
  runtime::Frame fm, fs;
  ASSERT_EQ(ref.render(cam, ReferenceOptions{}, &fm).message, "");
  runtime::RenderOptions ro;
  ro.lambda = obj.finestLevel();
  ro.transition = runtime::Transition::Discrete;
  ASSERT_EQ(runtime::CpuRenderer().render(obj, cam, ro, &fs).message, "");
  *iou = coverageIoU(fm, fs);
  *psnr = runtime::psnrSrgb(fm, fs);
}

TEST(MeshReference, AgreesWithTheSvoOfASphereAndABox) {
  // Measured on this code (160x120, finest level, oblique view): sphere r = 1 at 128^3:
  // IoU 0.961, PSNR 24.0 dB; box at 64^3: IoU > 0.97, PSNR 22.1 dB. Both are dominated by the
  // silhouette, which the conservative voxelization grows by up to half a voxel diagonal; where
  // both images are covered, the colours agree (median difference 0 on Wuson, docs/REFERENCE.md).
  // The bounds leave about 1 dB of margin (the pixel convention is pinned exactly by the two
  // tests above).
  double iou = 0, psnr = 0;
  compareWithSvo(sphereScene(1.0, 32, 64), 128, &iou, &psnr);
  EXPECT_GT(iou, 0.95);
  EXPECT_GT(psnr, 23.0);
  compareWithSvo(boxScene({-1, -0.6f, -0.8f}, {1, 0.7f, 0.9f}), 64, &iou, &psnr);
  EXPECT_GT(iou, 0.95);
  EXPECT_GT(psnr, 21.0);
}

TEST(MeshReference, DeterministicForAnyThreadCount) {
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(sphereScene(1.0, 24, 48), &ref));
  const runtime::Camera cam = runtime::defaultCamera(ref.bounds(), 97, 61);
  ReferenceOptions one, all;
  one.max_threads = 1;
  runtime::Frame a, b;
  ASSERT_EQ(ref.render(cam, one, &a).message, "");
  ASSERT_EQ(ref.render(cam, all, &b).message, "");
  EXPECT_EQ(a.color, b.color);
  EXPECT_EQ(a.depth, b.depth);
  EXPECT_EQ(a.ids, b.ids);
  EXPECT_EQ(a.coverage, b.coverage);
}

// Skipping the pixels outside the projected bounds (the default) must not change a pixel: on a
// sphere, the default framing, a close view cut by the image border and a view from inside; on
// a box seen head-on, whose silhouette is the projected rectangle itself (so a rectangle even a
// pixel too small would lose covered pixels).
TEST(MeshReference, CullingOutsideTheBoundsChangesNoPixel) {
  MeshReference sphere, box;
  ASSERT_FALSE(MeshReference::build(sphereScene(1.0, 24, 48), &sphere));
  ASSERT_FALSE(MeshReference::build(boxScene({-1, -1, -1}, {1, 1, 1}), &box));
  runtime::Camera framed = runtime::defaultCamera(sphere.bounds(), 97, 61);
  runtime::Camera close = framed;
  close.eye = glm::dvec3(0.4, -0.3, 1.6);
  close.target = glm::dvec3(0.9, 0.2, 0.0);
  runtime::Camera inside = framed;
  inside.eye = glm::dvec3(0.1, 0.2, 0.3);
  inside.target = glm::dvec3(0.0, 0.0, -1.0);
  runtime::Camera headOn = framed;
  headOn.eye = glm::dvec3(0.0, 0.0, 4.0);
  headOn.target = glm::dvec3(0.0, 0.0, 0.0);
  const std::pair<const MeshReference*, runtime::Camera> cases[] = {
      {&sphere, framed}, {&sphere, close}, {&sphere, inside}, {&box, headOn}};
  for (const auto& [ref, cam] : cases) {
    ReferenceOptions culled, every;
    every.cull_outside_bounds = false;
    for (ReferenceOptions* o : {&culled, &every}) {  // culled pixels are filled, not traced: not 0
      o->background[0] = 10;
      o->background[1] = 20;
      o->background[2] = 30;
    }
    runtime::Frame a, b;
    ASSERT_EQ(ref->render(cam, culled, &a).message, "");
    ASSERT_EQ(ref->render(cam, every, &b).message, "");
    EXPECT_GT(a.stats.pixels_covered, 300u);
    std::size_t background = 0;
    for (std::size_t p = 0; p < a.coverage.size(); ++p) {
      if (a.coverage[p]) continue;
      ++background;
      ASSERT_EQ(a.color[3 * p], 10);
      ASSERT_EQ(a.color[3 * p + 1], 20);
      ASSERT_EQ(a.color[3 * p + 2], 30);
    }
    if (ref == &sphere && cam.eye == framed.eye) {
      EXPECT_GT(background, 1000u);
    }
    EXPECT_EQ(a.color, b.color);
    EXPECT_EQ(a.depth, b.depth);
    EXPECT_EQ(a.ids, b.ids);
    EXPECT_EQ(a.coverage, b.coverage);
  }
}

TEST(MeshReference, FaceNormalsShadeFlat) {
  // With interpolated normals a sphere's pixels vary smoothly; with face normals every pixel of
  // one triangle gets the same colour, so fewer distinct colours appear.
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(sphereScene(1.0, 8, 16), &ref));
  const runtime::Camera cam = runtime::defaultCamera(ref.bounds(), 64, 64);
  ReferenceOptions flat;
  flat.normals = NormalSource::Face;
  runtime::Frame s, f;
  ASSERT_EQ(ref.render(cam, ReferenceOptions{}, &s).message, "");
  ASSERT_EQ(ref.render(cam, flat, &f).message, "");
  EXPECT_EQ(s.coverage, f.coverage);
  std::map<std::uint32_t, std::set<std::uint32_t>> colours;  // triangle -> colours seen
  for (std::size_t p = 0; p < f.ids.size(); ++p)
    if (f.ids[p]) colours[f.ids[p]].insert(f.color[3 * p] | (f.color[3 * p + 1] << 8) | (f.color[3 * p + 2] << 16));
  for (const auto& [tri, set] : colours) EXPECT_EQ(set.size(), 1u) << "triangle " << tri;
  EXPECT_NE(s.color, f.color);
}

// A UV sphere of radius 0.8 without the triangles above z = 0.3 (a hole facing +z), with its
// vertex normals times `sign` (+1 outward, -1 inward).
bake::Scene openSphereScene(float sign) {
  bake::Scene s = sphereScene(0.8, 24, 48);
  bake::MeshPart& p = s.parts[0];
  std::vector<std::array<std::uint32_t, 3>> kept;
  for (const auto& t : p.triangles)
    if (p.positions[t[0]][2] + p.positions[t[1]][2] + p.positions[t[2]][2] <= 0.9f) kept.push_back(t);
  p.triangles = kept;
  for (auto& n : p.normals)
    for (float& c : n) c *= sign;
  testutil::updateBounds(&s);
  return s;
}

// Two-sided lighting (the default): the inside of the open sphere, seen through its hole, is lit
// exactly as if its normals pointed inward (faceViewer of n and of -n is the same vector), in
// the reference as in the SVO renderers; one-sided, it gets the ambient term alone. The CPU
// render of its bake lights the inner wall the same way.
TEST(MeshReference, InsideOfAnOpenSurfaceIsLitLikeTheOutside) {
  MeshReference out, in;
  ASSERT_FALSE(MeshReference::build(openSphereScene(1.0f), &out));
  ASSERT_FALSE(MeshReference::build(openSphereScene(-1.0f), &in));
  runtime::Camera cam;
  cam.eye = {0.15, 0.1, 3.2};
  cam.fov_deg = 40.0;
  cam.width = cam.height = 96;
  ReferenceOptions two, one;
  one.shading.two_sided = false;
  runtime::Frame o2, i2, o1;
  ASSERT_EQ(out.render(cam, two, &o2).message, "");
  ASSERT_EQ(in.render(cam, two, &i2).message, "");
  ASSERT_EQ(out.render(cam, one, &o1).message, "");
  EXPECT_EQ(o2.coverage, i2.coverage);
  EXPECT_EQ(o2.color, i2.color) << "two-sided: the normals' orientation does not matter";
  std::uint8_t ambient[3];
  runtime::Shader(one.shading, runtime::cameraBasis(cam)).shadeLit(glm::vec3(1.0f), one.shading.ambient, ambient);
  int inner = 0;
  double lit = 0;
  for (std::size_t p = 0; p < o2.coverage.size(); ++p) {
    if (!o2.coverage[p] || o2.depth[p] < 3.65f) continue;  // the far inner wall, z < -0.45
    ++inner;
    lit += o2.color[3 * p];
    EXPECT_EQ(o1.color[3 * p], ambient[0]) << "one-sided: ambient only";
  }
  ASSERT_GT(inner, 1000);
  lit /= inner;
  EXPECT_GT(lit, ambient[0] + 60.0);
  // The SVO of the open sphere (CPU tracer, finest level): its inner wall is lit like the mesh's.
  runtime::SvoObject obj;
  testutil::bakeToObject(openSphereScene(1.0f), 128, &obj);
  runtime::RenderOptions ro;
  ro.lambda = obj.finestLevel();
  ro.transition = runtime::Transition::Discrete;
  runtime::Frame fs;
  ASSERT_EQ(runtime::CpuRenderer().render(obj, cam, ro, &fs).message, "");
  double svoLit = 0;
  int svoInner = 0;
  for (std::size_t p = 0; p < fs.coverage.size(); ++p)
    if (fs.coverage[p] && o2.coverage[p] && o2.depth[p] >= 3.65f) svoLit += fs.color[3 * p], ++svoInner;
  ASSERT_GT(svoInner, 1000);
  svoLit /= svoInner;
  std::printf("inner wall mean: mesh %.2f, svo %.2f, one-sided %d\n", lit, svoLit, ambient[0]);
  EXPECT_NEAR(svoLit, lit, 3.0);
}

TEST(MeshReference, ClosestPointAndTieRule) {
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(boxScene({-1, -1, -1}, {1, 1, 1}), &ref));
  ClosestPoint c = ref.closest({0.25, 0.5, 3.0});
  ASSERT_TRUE(c.found);
  EXPECT_NEAR(c.distance, 2.0, 1e-12);
  EXPECT_NEAR(c.point[2], 1.0, 1e-12);
  // Triangles 2 and 3 are the z = +1 face (the second quad of boxScene).
  EXPECT_TRUE(c.triangle == 2 || c.triangle == 3);
  // The centre is 1 from every face: the tie goes to the lowest triangle index.
  c = ref.closest({0, 0, 0});
  EXPECT_NEAR(c.distance, 1.0, 1e-12);
  EXPECT_EQ(c.triangle, 0u);
}

TEST(MeshReference, Errors) {
  MeshReference ref;
  bake::Scene empty;
  EXPECT_EQ(MeshReference::build(empty, &ref).code, bake::ErrorCode::InvalidInput);
  bake::Scene bad = boxScene({0, 0, 0}, {1, 1, 1});
  bad.parts[0].triangles[0][1] = 99;
  EXPECT_EQ(MeshReference::build(bad, &ref).code, bake::ErrorCode::InvalidInput);
  bake::Error e = MeshReference::load("/nonexistent/mesh.obj", &ref);
  EXPECT_EQ(e.code, bake::ErrorCode::IoError);
  EXPECT_NE(e.message.find("/nonexistent/mesh.obj"), std::string::npos);
  ASSERT_FALSE(MeshReference::build(boxScene({0, 0, 0}, {1, 1, 1}), &ref));
  runtime::Camera cam;
  cam.width = 0;
  runtime::Frame f;
  EXPECT_NE(ref.render(cam, ReferenceOptions{}, &f).message, "");
  cam = runtime::Camera{};
  ReferenceOptions dark;
  dark.shading.mode = runtime::LightMode::World;
  dark.shading.light = glm::vec3(0.0f);
  const svo::runtime::Error why = ref.render(cam, dark, &f);
  EXPECT_EQ(why.code, svo::runtime::ErrorCode::InvalidArgument);
  EXPECT_EQ(why.message, "light direction must be finite and non-zero, with a length between 1e-15 and 1e15");
  EXPECT_EQ(ref.render(cam, ReferenceOptions{}, &f).message, "");
  MeshReference none;
  EXPECT_NE(none.render(runtime::Camera{}, ReferenceOptions{}, &f).message, "");
}

TEST(MeshReference, LoadsEveryFormatThroughTheImporter) {
  // The same model in two formats of assimp-testmodels (positions equal to about 1e-3) gives
  // nearly the same silhouette.
  const std::string dir = SVO_ASSIMP_MODELS_DIR;
  MeshReference a, b;
  bake::Error ea = MeshReference::load(dir + "/PLY/Wuson.ply", &a);
  bake::Error eb = MeshReference::load(dir + "/OBJ/WusonOBJ.obj", &b);
  if (ea.code == bake::ErrorCode::IoError || eb.code == bake::ErrorCode::IoError) GTEST_SKIP() << "assimp-testmodels missing";
  ASSERT_FALSE(ea) << ea.message;
  ASSERT_FALSE(eb) << eb.message;
  EXPECT_EQ(a.triangles(), b.triangles());
  const runtime::Camera cam = runtime::defaultCamera(a.bounds(), 80, 60);
  ReferenceOptions flat;
  flat.normals = NormalSource::Face;
  runtime::Frame fa, fb;
  ASSERT_EQ(a.render(cam, flat, &fa).message, "");
  ASSERT_EQ(b.render(cam, flat, &fb).message, "");
  EXPECT_GT(fa.stats.pixels_covered, 150u);  // 214 px measured
  EXPECT_GT(coverageIoU(fa, fb), 0.98);
}

}  // namespace
}  // namespace svo::reference
