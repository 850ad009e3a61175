// The meshoptimizer LOD chain (svo/reference/mesh_lod.h): halving, accumulated error, memory,
// determinism and screen-space-error switching.
#include "reference_test_util.h"

#include "svo/reference/mesh_lod.h"
#include "svo/reference/reference.h"
#include "svo/runtime/image_metrics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace svo::reference {
namespace {

TEST(MeshLodChain, HalvesTrianglesWithGrowingErrorAndShrinkingMemory) {
  const bake::Scene sphere = testutil::sphereScene(1.0, 48, 96);  // 9,024 triangles
  std::vector<MeshLod> chain;
  ASSERT_FALSE(buildLodChain(sphere, MeshLodOptions{}, &chain));
  ASSERT_GE(chain.size(), 6u);
  EXPECT_EQ(chain[0].triangles, 9024u);
  EXPECT_EQ(chain[0].error, 0.0);
  // 9,024 vertex-normal vertices of 24 bytes (position + normal), 12 bytes per triangle.
  EXPECT_EQ(chain[0].vertex_bytes, 24u * sphere.parts[0].positions.size());
  EXPECT_EQ(chain[0].index_bytes, 12u * 9024u);
  for (std::size_t k = 1; k < chain.size(); ++k) {
    SCOPED_TRACE(k);
    const double ratio = static_cast<double>(chain[k].triangles) / static_cast<double>(chain[k - 1].triangles);
    EXPECT_GT(ratio, 0.35);
    EXPECT_LE(ratio, 0.55);
    EXPECT_GE(chain[k].error, chain[k - 1].error);
    EXPECT_GT(chain[k].step_error, 0.0);
    EXPECT_NEAR(chain[k].error, chain[k - 1].error + chain[k].step_error, 1e-12);
    EXPECT_LT(chain[k].bytes(), chain[k - 1].bytes());
    EXPECT_EQ(chain[k].index_bytes, 12u * chain[k].triangles);
    EXPECT_EQ(chain[k].scene.bounds_min, sphere.bounds_min);
    // Every vertex is referenced (compacted) and carries its normal.
    EXPECT_EQ(chain[k].scene.parts[0].normals.size(), chain[k].scene.parts[0].positions.size());
  }
  // The chain ends at the floor (or where meshoptimizer stops).
  EXPECT_LE(chain.back().triangles, 2 * MeshLodOptions{}.min_triangles);
  // A sphere of radius 1 reduced to ~100 triangles deviates by a few hundredths to a tenth.
  EXPECT_GT(chain.back().error, 0.005);
  EXPECT_LT(chain.back().error, 0.5);
}

TEST(MeshLodChain, Deterministic) {
  const bake::Scene sphere = testutil::sphereScene(1.0, 24, 48);
  std::vector<MeshLod> a, b;
  ASSERT_FALSE(buildLodChain(sphere, MeshLodOptions{}, &a));
  ASSERT_FALSE(buildLodChain(sphere, MeshLodOptions{}, &b));
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a[k].error, b[k].error);
    EXPECT_EQ(a[k].scene.parts[0].triangles, b[k].scene.parts[0].triangles);
    EXPECT_EQ(a[k].scene.parts[0].positions, b[k].scene.parts[0].positions);
  }
}

TEST(MeshLodChain, Errors) {
  std::vector<MeshLod> chain;
  MeshLodOptions o;
  o.ratio = 1.0;
  EXPECT_EQ(buildLodChain(testutil::sphereScene(1.0, 8, 16), o, &chain).code, bake::ErrorCode::InvalidArgument);
  EXPECT_EQ(buildLodChain(bake::Scene{}, MeshLodOptions{}, &chain).code, bake::ErrorCode::InvalidInput);
}

TEST(MeshLodChain, ScreenSpaceErrorSwitching) {
  const bake::Scene sphere = testutil::sphereScene(1.0, 48, 96);
  std::vector<MeshLod> chain;
  ASSERT_FALSE(buildLodChain(sphere, MeshLodOptions{}, &chain));
  runtime::Bounds b;
  b.min = glm::vec3(-1.0f);
  b.max = glm::vec3(1.0f);
  runtime::Camera cam;
  cam.width = 640;
  cam.height = 480;
  cam.fov_deg = 60.0;
  cam.target = {0, 0, 0};
  // p = e * H / (2 d tan(fovy/2)), d = view-axis depth of the nearest bounds corner = D - 1.
  cam.eye = {0, 0, 11.0};
  EXPECT_NEAR(projectedErrorPixels(0.1, cam, b), 0.1 * 480 / (2 * 10.0 * std::tan(30.0 * M_PI / 180.0)), 1e-9);
  std::size_t prev = 0;
  for (double D : {1.5, 3.0, 6.0, 12.0, 24.0, 48.0, 96.0, 1000.0}) {
    cam.eye = {0, 0, D};
    const std::size_t k = selectLod(chain, cam, b);
    SCOPED_TRACE(D);
    EXPECT_LT(projectedErrorPixels(chain[k].error, cam, b), 1.0);
    if (k + 1 < chain.size()) {
      EXPECT_GE(projectedErrorPixels(chain[k + 1].error, cam, b), 1.0);
    }
    EXPECT_GE(k, prev) << "farther cameras never pick a finer LOD";
    prev = k;
  }
  EXPECT_EQ(prev, chain.size() - 1) << "at 1000 units the coarsest LOD is under a pixel";
  cam.eye = {0, 0, 0.5};  // inside the bounds
  EXPECT_EQ(selectLod(chain, cam, b), 0u);
}

TEST(MeshLodChain, CoarserLodsRenderFartherFromTheFullMesh) {
  const bake::Scene sphere = testutil::sphereScene(1.0, 48, 96);
  std::vector<MeshLod> chain;
  ASSERT_FALSE(buildLodChain(sphere, MeshLodOptions{}, &chain));
  MeshReference full;
  ASSERT_FALSE(MeshReference::build(chain[0].scene, &full));
  const runtime::Camera cam = runtime::defaultCamera(full.bounds(), 160, 120);
  runtime::Frame ref;
  ASSERT_EQ(full.render(cam, ReferenceOptions{}, &ref).message, "");
  MeshReference l1, last;
  ASSERT_FALSE(MeshReference::build(chain[1].scene, &l1));
  ASSERT_FALSE(MeshReference::build(chain.back().scene, &last));
  runtime::Frame f1, fl;
  ASSERT_EQ(l1.render(cam, ReferenceOptions{}, &f1).message, "");
  ASSERT_EQ(last.render(cam, ReferenceOptions{}, &fl).message, "");
  EXPECT_GT(runtime::psnrSrgb(ref, f1), runtime::psnrSrgb(ref, fl));
}

}  // namespace
}  // namespace svo::reference
