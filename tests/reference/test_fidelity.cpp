// Voxelization fidelity (svo/reference/fidelity.h) on analytic meshes with known answers.
#include "reference_test_util.h"

#include "svo/bake/voxelize.h"
#include "svo/reference/fidelity.h"

#include <gtest/gtest.h>

#include <cmath>

namespace svo::reference {
namespace {

constexpr double kSqrt3Half = 0.86602540378443864676;

void voxelizeAt(const bake::Scene& s, std::uint32_t res, bake::GridSpec* grid, std::vector<bake::Leaf>* leaves) {
  ASSERT_FALSE(bake::makeGrid(s.bounds_min, s.bounds_max, res, 0.0, grid));
  ASSERT_FALSE(bake::voxelize(s, *grid, bake::VoxelizeOptions{}, leaves, nullptr));
}

TEST(ExactSurfaceVoxels, KnownCountsOnAQuad) {
  // Unit grid at the origin; a quad spanning x in [2.25, 5.75], y in [1.25, 3.75]: inside the
  // cells z = 7 at z = 7.5 (4 x 3 = 12 cells), on the shared face z = 8 of two layers (24).
  bake::GridSpec g;
  g.resolution = 16;
  g.voxel_size = 1.0f;
  for (float z : {7.5f, 8.0f}) {
    bake::Scene s;
    bake::MeshPart p;
    p.positions = {{2.25f, 1.25f, z}, {5.75f, 1.25f, z}, {5.75f, 3.75f, z}, {2.25f, 3.75f, z}};
    p.triangles = {{0, 1, 2}, {0, 2, 3}};
    s.parts.push_back(p);
    std::vector<std::uint64_t> cells;
    ASSERT_FALSE(exactSurfaceVoxels(s, g, &cells));
    EXPECT_EQ(cells.size(), z == 7.5f ? 12u : 24u);
  }
}

TEST(ExactSurfaceVoxels, MatchesTheBakeTestsBruteForce) {
  const bake::Scene s = testutil::sphereScene(1.0, 12, 24);
  bake::GridSpec g;
  ASSERT_FALSE(bake::makeGrid(s.bounds_min, s.bounds_max, 32, 0.0, &g));
  std::vector<std::uint64_t> cells;
  ASSERT_FALSE(exactSurfaceVoxels(s, g, &cells));
  const std::set<std::uint64_t> brute = bake::testutil::bruteForceCells(s, g);
  EXPECT_EQ(std::vector<std::uint64_t>(brute.begin(), brute.end()), cells);
}

// A box whose faces cut through cells, voxelized at 32^3.
class BoxFidelity : public ::testing::Test {
 protected:
  void SetUp() override {
    const bake::Scene box = testutil::boxScene({0.1f, 0.2f, 0.05f}, {0.83f, 0.71f, 0.9f});
    ASSERT_FALSE(MeshReference::build(box, &ref));
    voxelizeAt(box, 32, &g, &leaves);
  }
  MeshReference ref;
  bake::GridSpec g;
  std::vector<bake::Leaf> leaves;
};

TEST_F(BoxFidelity, CompleteAndWithinHalfADiagonal) {
  FidelityReport r;
  ASSERT_FALSE(measureFidelity(ref, g, leaves, FidelityOptions{}, &r));
  EXPECT_EQ(r.voxels, leaves.size());
  EXPECT_EQ(r.exact_voxels, leaves.size());
  EXPECT_EQ(r.missing, 0u);
  EXPECT_EQ(r.extra, 0u);
  EXPECT_LE(r.hausdorff_voxel_to_mesh, kSqrt3Half + 1e-6);
  EXPECT_GT(r.hausdorff_voxel_to_mesh, 0.1);  // shell voxels straddle the faces
  EXPECT_EQ(r.hausdorff_mesh_to_voxel, 0.0);
  EXPECT_GT(r.mesh_samples, 4 * leaves.size() / 2);
  // Face voxels carry their face's normal; edge and corner voxels the nearest face's, the same
  // triangle the tie rule picks here.
  EXPECT_EQ(r.normal_err_p95_deg, 0.0);
  EXPECT_LT(r.normal_err_mean_deg, 1.0);
}

TEST_F(BoxFidelity, DetectsMissingAndExtraVoxelsAndFlippedNormals) {
  std::vector<bake::Leaf> holed(leaves.begin() + 10, leaves.end());  // drop 10 voxels
  // Add 5 voxels deep inside the box (centre region, 6+ voxels from every face), normals flipped.
  for (std::uint32_t i = 0; i < 5; ++i) {
    bake::Leaf l;
    l.morton = bake::geom::mortonEncode(14 + i, 14, 15);
    l.normal = {0, 0, -1};
    holed.push_back(l);
  }
  FidelityReport r;
  ASSERT_FALSE(measureFidelity(ref, g, holed, FidelityOptions{}, &r));
  EXPECT_EQ(r.missing, 10u);
  EXPECT_EQ(r.extra, 5u);
  EXPECT_GT(r.hausdorff_voxel_to_mesh, 3.0);
  EXPECT_GT(r.hausdorff_mesh_to_voxel, 0.0);
  EXPECT_GT(r.normal_err_mean_deg, 0.1);
  // Duplicates and leaves outside the grid are refused.
  std::vector<bake::Leaf> dup = leaves;
  dup.push_back(leaves[0]);
  EXPECT_EQ(measureFidelity(ref, g, dup, FidelityOptions{}, &r).code, bake::ErrorCode::InvalidArgument);
  std::vector<bake::Leaf> out = leaves;
  out[0].morton = bake::geom::mortonEncode(40, 0, 0);
  EXPECT_EQ(measureFidelity(ref, g, out, FidelityOptions{}, &r).code, bake::ErrorCode::InvalidArgument);
}

TEST(Fidelity, SphereAtTwoResolutions) {
  const bake::Scene sphere = testutil::sphereScene(1.0, 24, 48);
  MeshReference ref;
  ASSERT_FALSE(MeshReference::build(sphere, &ref));
  for (std::uint32_t res : {16u, 64u}) {
    SCOPED_TRACE(res);
    bake::GridSpec g;
    std::vector<bake::Leaf> leaves;
    voxelizeAt(sphere, res, &g, &leaves);
    FidelityReport r;
    ASSERT_FALSE(measureFidelity(ref, g, leaves, FidelityOptions{}, &r));
    EXPECT_EQ(r.missing, 0u);
    EXPECT_EQ(r.extra, 0u);
    EXPECT_LE(r.hausdorff_voxel_to_mesh, kSqrt3Half + 1e-6);
    EXPECT_EQ(r.hausdorff_mesh_to_voxel, 0.0);
    // Smooth vertex normals against flat faces of a 24x48 sphere: a few degrees.
    EXPECT_LT(r.normal_err_p95_deg, 10.0);
  }
}

}  // namespace
}  // namespace svo::reference
