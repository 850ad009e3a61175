// Voxelization: grid choice, conservative completeness against a brute-force SAT voxelizer,
// Hausdorff bound, leaf-count bands, normals, colours and determinism.
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <random>
#include <cstring>
#include <set>

#include "bake_test_util.h"
#include "svo/bake/bake.h"
#include "svo/bake/voxelize.h"
#include "svo/format/format.h"

using namespace svo::bake;
using namespace svo::bake::testutil;

namespace {

std::vector<Leaf> run(const Scene& s, const GridSpec& g) {
  std::vector<Leaf> leaves;
  VoxelizeStats st;
  Error e = voxelize(s, g, VoxelizeOptions{}, &leaves, &st);
  EXPECT_FALSE(e) << e.message;
  return leaves;
}

GridSpec grid(const Scene& s, std::uint32_t res) {
  GridSpec g;
  Error e = makeGrid(s.bounds_min, s.bounds_max, res, 0, &g);
  EXPECT_FALSE(e) << e.message;
  return g;
}

// The voxelizer's set equals the brute-force set (cells whose closed box meets a triangle), and
// every voxel centre is within sqrt(3)/2 voxel of the surface.
void expectExactSurface(const Scene& s, const GridSpec& g, const std::vector<Leaf>& leaves) {
  const std::set<std::uint64_t> expected = bruteForceCells(s, g);
  std::set<std::uint64_t> got;
  for (const Leaf& l : leaves) got.insert(l.morton);
  ASSERT_EQ(got.size(), leaves.size()) << "duplicate leaves";
  std::size_t missing = 0, extra = 0;
  for (auto c : expected) missing += got.count(c) == 0;
  for (auto c : got) extra += expected.count(c) == 0;
  EXPECT_EQ(missing, 0u) << "cells touched by a triangle but not on";
  EXPECT_EQ(extra, 0u) << "cells on that no triangle touches";
  for (const Leaf& l : leaves) {
    std::uint32_t x, y, z;
    geom::mortonDecode(l.morton, &x, &y, &z);
    ASSERT_LT(x, g.resolution);
    ASSERT_LT(y, g.resolution);
    ASSERT_LT(z, g.resolution);
    const double d = distanceToScene(s, g, {x + 0.5, y + 0.5, z + 0.5});
    ASSERT_LE(d, std::sqrt(3.0) / 2 + 1e-6) << "voxel centre too far from the surface";
  }
}

}  // namespace

TEST(Grid, CentredCoversBoundsAndRejectsBadResolution) {
  GridSpec g;
  ASSERT_FALSE(makeGrid({-1, -2, 0}, {3, 2, 1}, 64, 0, &g));
  EXPECT_EQ(g.resolution, 64u);
  EXPECT_NEAR(g.voxel_size, 4.0 / 64, 1e-6);
  // Centred: the cube spans [1 - 2, 1 + 2] on x, [-2, 2] on y, [0.5 - 2, 0.5 + 2] on z.
  EXPECT_NEAR(g.origin[0], -1.0, 1e-6);
  EXPECT_NEAR(g.origin[1], -2.0, 1e-6);
  EXPECT_NEAR(g.origin[2], -1.5, 1e-6);
  EXPECT_EQ(makeGrid({0, 0, 0}, {1, 1, 1}, 100, 0, &g).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(makeGrid({0, 0, 0}, {1, 1, 1}, 0, 0, &g).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(makeGrid({0, 0, 0}, {1, 1, 1}, 131072, 0, &g).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(makeGrid({1, 1, 1}, {1, 1, 1}, 64, 0, &g).code, ErrorCode::InvalidInput);
}

TEST(Grid, VoxelSizeChoosesPowerOfTwoResolution) {
  GridSpec g;
  ASSERT_FALSE(makeGrid({0, 0, 0}, {10, 1, 1}, 0, 0.1, &g));
  EXPECT_EQ(g.resolution, 128u);  // 100 cells needed
  EXPECT_NEAR(g.voxel_size, 0.1, 1e-6);
  EXPECT_EQ(makeGrid({0, 0, 0}, {1e6, 1, 1}, 0, 1e-3, &g).code, ErrorCode::InvalidArgument);
}

TEST(Grid, FarFromOriginStillCoversBounds) {
  // Float rounding of a large origin must not leave the max corner outside the grid.
  const std::array<float, 3> lo{1e6f, -1e6f, 12345.678f}, hi{1e6f + 1.f, -1e6f + 0.3f, 12346.f};
  for (std::uint32_t res : {1u, 2u, 64u, 1024u, 65536u}) {
    GridSpec g;
    ASSERT_FALSE(makeGrid(lo, hi, res, 0, &g));
    for (int a = 0; a < 3; ++a) {
      EXPECT_GE((double(lo[a]) - g.origin[a]) / g.voxel_size, 0.0);
      EXPECT_LE((double(hi[a]) - g.origin[a]) / g.voxel_size, double(res));
    }
  }
}

TEST(Geometry, TriangleBoxOverlapClosedBoxes) {
  using geom::triangleBoxOverlap;
  // Touching a face, an edge and a corner counts (closed box).
  EXPECT_TRUE(triangleBoxOverlap({0.5, 0.5, 0.5}, 0.5, {1, 0, 0}, {1, 1, 0}, {1, 0, 1}));
  EXPECT_TRUE(triangleBoxOverlap({0.5, 0.5, 0.5}, 0.5, {1, 1, 0}, {2, 2, 0}, {1, 1, 1}));
  EXPECT_TRUE(triangleBoxOverlap({0.5, 0.5, 0.5}, 0.5, {1, 1, 1}, {2, 1, 1}, {1, 2, 1}));
  EXPECT_FALSE(triangleBoxOverlap({0.5, 0.5, 0.5}, 0.5, {1.01, 0, 0}, {1.01, 1, 0}, {1.01, 0, 1}));
  // Separated only along an edge cross product axis.
  EXPECT_FALSE(triangleBoxOverlap({0, 0, 0}, 0.5, {1.2, 0, -5}, {0, 1.2, -5}, {0.6, 0.6, 5}));
  EXPECT_TRUE(triangleBoxOverlap({0, 0, 0}, 0.5, {0.9, 0, -5}, {0, 0.9, -5}, {0.45, 0.45, 5}));
}

TEST(Geometry, MortonRoundTripAndSlotOrder) {
  std::mt19937 rng(7);
  for (int i = 0; i < 1000; ++i) {
    const std::uint32_t x = rng() & 0xFFFF, y = rng() & 0xFFFF, z = rng() & 0xFFFF;
    std::uint32_t a, b, c;
    geom::mortonDecode(geom::mortonEncode(x, y, z), &a, &b, &c);
    EXPECT_EQ(a, x);
    EXPECT_EQ(b, y);
    EXPECT_EQ(c, z);
  }
  // Slot k = x | y<<1 | z<<2 (format.h).
  EXPECT_EQ(geom::mortonEncode(1, 0, 0), 1u);
  EXPECT_EQ(geom::mortonEncode(0, 1, 0), 2u);
  EXPECT_EQ(geom::mortonEncode(0, 0, 1), 4u);
}

TEST(Voxelize, SingleTrianglesAcrossCellsAreExact) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (int trial = 0; trial < 20; ++trial) {
    Scene s;
    MeshPart p;
    for (int v = 0; v < 3; ++v) p.positions.push_back({u(rng), u(rng), u(rng)});
    // Two far points pin the bounds so that the triangle cuts cells at arbitrary positions.
    p.positions.push_back({-1.5f, -1.5f, -1.5f});
    p.positions.push_back({1.5f, 1.5f, 1.5f});
    p.positions.push_back({1.5f, 1.5f, 1.49f});
    p.triangles.push_back({0, 1, 2});
    p.triangles.push_back({3, 3, 3});  // degenerate: skipped
    p.triangles.push_back({4, 5, 4});  // degenerate: skipped
    s.parts.push_back(p);
    updateBounds(&s);
    const std::uint32_t res = trial % 2 ? 16 : 32;
    const GridSpec g = grid(s, res);
    std::vector<Leaf> leaves;
    VoxelizeStats st;
    ASSERT_FALSE(voxelize(s, g, VoxelizeOptions{}, &leaves, &st));
    EXPECT_EQ(st.degenerate_triangles, 2u);
    expectExactSurface(s, g, leaves);
  }
}

TEST(Voxelize, GridAlignedTriangleTouchingCellBoundaries) {
  // Vertices on cell corners: every cell sharing a face, an edge or a corner with it is on.
  Scene s;
  MeshPart p;
  p.positions = {{0, 0, 0}, {8, 0, 0}, {0, 8, 0}, {8, 8, 8}, {0, 0, 8}};
  p.triangles = {{0, 1, 2}, {3, 3, 4}};
  s.parts.push_back(p);
  updateBounds(&s);
  s.bounds_min = {0, 0, 0};
  s.bounds_max = {8, 8, 8};
  const GridSpec g = grid(s, 8);  // h = 1, origin 0: the triangle lies in the plane z = 0
  ASSERT_NEAR(g.voxel_size, 1.0f, 1e-6);
  const auto leaves = run(s, g);
  expectExactSurface(s, g, leaves);
  // Cells (x, y, 0) with x + y <= 8 (their corner (x, y) touches the triangle x + y <= 8).
  EXPECT_EQ(leaves.size(), 43u);
}

TEST(Voxelize, ClosedBoxExactCount) {
  const Scene s = boxScene(-1, 1);
  const GridSpec g = grid(s, 32);
  const auto leaves = run(s, g);
  // Faces lie on the grid's outer planes: exactly the shell of the cube.
  EXPECT_EQ(leaves.size(), 32u * 32 * 32 - 30u * 30 * 30);
  expectExactSurface(s, g, leaves);
}

TEST(Voxelize, OpenBoxDoesNotFlood) {
  Scene s = boxScene(-1, 1);
  s.parts[0].triangles.resize(10);  // drop one face: an open mesh
  // Rotate slightly off-grid so faces cut through cells.
  for (auto& v : s.parts[0].positions) {
    const float x = v[0], y = v[1];
    v[0] = 0.96f * x - 0.28f * y;
    v[1] = 0.28f * x + 0.96f * y;
  }
  updateBounds(&s);
  const GridSpec g = grid(s, 32);
  const auto leaves = run(s, g);
  expectExactSurface(s, g, leaves);  // no interior voxel (each is within sqrt(3)/2 of a face)
}

TEST(Voxelize, ThinPlaneFlatScene) {
  // Zero extent along z: the grid is centred on the plane, which lies on the cell boundary
  // z = res/2, so both adjacent layers are on (closed boxes).
  Scene s;
  MeshPart p;
  p.positions = {{0, 0, 2}, {4, 0, 2}, {4, 4, 2}, {0, 4, 2}};
  p.triangles = {{0, 1, 2}, {0, 2, 3}};
  s.parts.push_back(p);
  updateBounds(&s);
  const GridSpec g = grid(s, 16);
  const auto leaves = run(s, g);
  EXPECT_EQ(leaves.size(), 2u * 16 * 16);
  expectExactSurface(s, g, leaves);

  // A tilted thin plane.
  for (auto& v : s.parts[0].positions) v[2] = 0.3f * v[0] + 0.11f * v[1];
  updateBounds(&s);
  const GridSpec g2 = grid(s, 32);
  const auto l2 = run(s, g2);
  expectExactSurface(s, g2, l2);
}

TEST(Voxelize, SphereCountNormalsAndHausdorff) {
  const double r = 1.0;
  const Scene s = sphereScene(r, 48, 96);
  const GridSpec g = grid(s, 64);
  const auto leaves = run(s, g);
  expectExactSurface(s, g, leaves);
  // Conservative cells per h^2 of a sphere: about the mean of |nx|+|ny|+|nz| = 1.5, plus the
  // cells only grazed. The band excludes both a thin 6-separating shell (about 1.0) and a
  // doubled shell (about 3.0).
  const double h = g.voxel_size;
  const double areaCells = 4 * 3.14159265358979 * r * r / (h * h);
  EXPECT_GT(leaves.size(), 1.3 * areaCells);
  EXPECT_LT(leaves.size(), 2.2 * areaCells);
  // The up-front estimate is within a factor of 2 of the result.
  const auto est = estimateLeafVoxels(s, g);
  EXPECT_GT(double(est), 0.5 * double(leaves.size()));
  EXPECT_LT(double(est), 2.0 * double(leaves.size()));
  // Normals: radial within a few degrees.
  double sum = 0, worst = 0;
  for (const Leaf& l : leaves) {
    std::uint32_t x, y, z;
    geom::mortonDecode(l.morton, &x, &y, &z);
    const double c[3] = {g.origin[0] + (x + 0.5) * h, g.origin[1] + (y + 0.5) * h,
                         g.origin[2] + (z + 0.5) * h};
    const double len = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    const double cosang = (c[0] * l.normal[0] + c[1] * l.normal[1] + c[2] * l.normal[2]) / len;
    const double ang = std::acos(std::min(1.0, cosang)) * 180 / 3.14159265358979;
    sum += ang;
    worst = std::max(worst, ang);
  }
  EXPECT_LT(sum / double(leaves.size()), 2.0);
  EXPECT_LT(worst, 5.0);
}

TEST(Voxelize, ColourFromTextureFactorAndVertexColour) {
  // A unit quad in z = 0 with a 4x4 texture: at res 4 the voxel centres sit on texel centres.
  Scene s;
  Texture t;
  t.width = t.height = 4;
  t.rgba.resize(64);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) {
      std::uint8_t* px = &t.rgba[(y * 4 + x) * 4];
      px[0] = static_cast<std::uint8_t>(40 + 60 * x);
      px[1] = static_cast<std::uint8_t>(30 + 70 * y);
      px[2] = 200;
      px[3] = 255;
    }
  s.textures.push_back(t);
  Material m;
  m.base_color = {1.0f, 0.5f, 1.0f, 1.0f};
  m.texture = 0;
  s.materials.push_back(m);
  MeshPart p;
  p.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  // uv: v = 1 - y so that texture row 0 (top) is at y = 1.
  p.uvs = {{0, 1}, {1, 1}, {1, 0}, {0, 0}};
  p.colors = {{1, 1, 0.25f, 1}, {1, 1, 0.25f, 1}, {1, 1, 0.25f, 1}, {1, 1, 0.25f, 1}};
  p.triangles = {{0, 1, 2}, {0, 2, 3}};
  p.material = 0;
  s.parts.push_back(p);
  updateBounds(&s);
  const GridSpec g = grid(s, 4);
  const auto leaves = run(s, g);
  ASSERT_EQ(leaves.size(), 2u * 16);  // plane on the boundary between two layers
  for (const Leaf& l : leaves) {
    std::uint32_t x, y, z;
    geom::mortonDecode(l.morton, &x, &y, &z);
    const std::uint32_t row = 3 - y;
    const std::uint8_t* px = &t.rgba[(row * 4 + x) * 4];
    EXPECT_NEAR(l.color[0], geom::srgbToLinear(px[0]), 1e-5);
    EXPECT_NEAR(l.color[1], 0.5 * geom::srgbToLinear(px[1]), 1e-5);
    EXPECT_NEAR(l.color[2], 0.25 * geom::srgbToLinear(px[2]), 1e-5);
    EXPECT_NEAR(std::fabs(l.normal[2]), 1.0, 1e-6);
  }
}

TEST(Voxelize, RejectsBadScenes) {
  Scene s = boxScene(0, 1);
  GridSpec g = grid(s, 8);
  std::vector<Leaf> leaves;
  VoxelizeStats st;
  Scene bad = s;
  bad.parts[0].triangles.push_back({0, 1, 99});
  Error e = voxelize(bad, g, VoxelizeOptions{}, &leaves, &st);
  EXPECT_EQ(e.code, ErrorCode::InvalidInput);
  EXPECT_NE(e.message.find("box"), std::string::npos) << e.message;
  bad = s;
  bad.parts[0].positions[3][1] = std::nanf("");
  EXPECT_EQ(voxelize(bad, g, VoxelizeOptions{}, &leaves, &st).code, ErrorCode::InvalidInput);
  bad = s;
  bad.parts[0].triangles = {{0, 0, 1}};
  EXPECT_EQ(voxelize(bad, g, VoxelizeOptions{}, &leaves, &st).code, ErrorCode::InvalidInput);
}

TEST(Voxelize, CancelStopsWithCancelled) {
  const Scene s = sphereScene(1.0, 16, 32);
  std::atomic<bool> flag{true};
  Progress progress;
  progress.setCancelFlag(&flag);
  VoxelizeOptions o;
  o.progress = &progress;
  std::vector<Leaf> leaves;
  VoxelizeStats st;
  EXPECT_EQ(voxelize(s, grid(s, 64), o, &leaves, &st).code, ErrorCode::Cancelled);
  EXPECT_TRUE(leaves.empty());
  BakeOptions bo;
  svo::format::Tree tree;
  EXPECT_EQ(bake(bo, s, &tree, nullptr, &progress).code, ErrorCode::Cancelled);
  EXPECT_TRUE(tree.levels.empty());
}

TEST(Bake, DeterministicAcrossThreadCounts) {
  Scene s = sphereScene(1.0, 24, 48, {0.1, -0.2, 0.3});
  Scene b = boxScene(-0.5f, 0.7f);
  s.parts.push_back(b.parts[0]);
  updateBounds(&s);
  std::vector<std::uint8_t> bytes[3];
  for (int i = 0; i < 3; ++i) {
    BakeOptions o;
    o.resolution = 64;
    o.threads = i == 0 ? 1u : 2u;
    o.metadata = "{}";
    svo::format::Tree tree;
    BakeStats st;
    Error e = bake(o, s, &tree, &st, nullptr);
    ASSERT_FALSE(e) << e.message;
    EXPECT_EQ(st.levels.size(), 7u);
    EXPECT_EQ(st.levels.back().nodes, st.leaf_voxels);
    EXPECT_EQ(st.levels.front().nodes, 1u);
    ASSERT_FALSE(svo::format::serialize(tree, &bytes[i]));
  }
  EXPECT_EQ(bytes[0], bytes[1]);
  EXPECT_EQ(bytes[1], bytes[2]);
}

TEST(Bake, BudgetRefusesBeforeVoxelizing) {
  const Scene s = sphereScene(1.0, 16, 32);
  BakeOptions o;
  o.resolution = 4096;
  o.max_voxels = 1000000;
  BakePlan plan;
  Error e = planBake(o, s, &plan);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_NE(e.message.find(std::to_string(plan.estimated_voxels)), std::string::npos) << e.message;
  // About 1.5 * 4 pi / h^2 with h = 2 / 4096.
  EXPECT_NEAR(double(plan.estimated_voxels), 1.5 * 4 * 3.14159 / std::pow(2.0 / 4096, 2), 0.1 * 1.5 * 4 * 3.14159 / std::pow(2.0 / 4096, 2));
  o.resolution = 64;
  o.max_memory = 1000;
  EXPECT_EQ(planBake(o, s, &plan).code, ErrorCode::OverBudget);
  o.max_memory = 0;
  EXPECT_FALSE(planBake(o, s, &plan));
}

// --max-voxels is a budget: raised, it lets a plan past the old 2^27 nodes per level through (a
// 16384^3 sphere, about 1.3 x 10^9 leaves), up to the format's 2^32 - 1 leaves on a level,
// beyond which the plan is refused naming that limit (32768^3: about 5 x 10^9).
TEST(Bake, RaisedVoxelBudgetStopsAtTheFormatLimit) {
  const Scene s = sphereScene(1.0, 16, 32);
  BakeOptions o;
  o.max_voxels = ~std::uint64_t{0};
  o.resolution = 16384;
  BakePlan plan;
  Error e = planBake(o, s, &plan);
  EXPECT_FALSE(e) << e.message;
  EXPECT_GT(plan.estimated_voxels, std::uint64_t{1} << 30);
  o.resolution = 32768;
  e = planBake(o, s, &plan);
  EXPECT_EQ(e.code, ErrorCode::OverBudget);
  EXPECT_GT(plan.estimated_voxels, std::uint64_t{svo::format::kMaxNodesPerLevel});
  EXPECT_NE(e.message.find("exceed the format's 4294967295 nodes per level"), std::string::npos) << e.message;
  EXPECT_EQ(checkFormatLimit(plan).message, e.message);
}

// ---- Real files through the importer ------------------------------------------------------------
#include "svo/bake/import.h"

namespace {

int wrapNearest(double t, int n, int mode) {
  // Nearest texel of coordinate t (in texels) under a glTF wrap mode, computed independently of
  // the voxelizer's bilinear sampler.
  long i = static_cast<long>(std::floor(t));
  if (mode == 33071) return static_cast<int>(std::clamp<long>(i, 0, n - 1));
  if (mode == 33648) {
    long m = ((i % (2L * n)) + 2L * n) % (2L * n);
    return static_cast<int>(m < n ? m : 2L * n - 1 - m);
  }
  return static_cast<int>(((i % n) + n) % n);
}

}  // namespace

TEST(VoxelizeFiles, BoxTexturedColoursMatchTheTexturePerFace) {
  Scene s;
  const std::string path = SVO_ASSIMP_MODELS_DIR "/glTF2/BoxTextured-glTF/BoxTextured.gltf";
  Error e = importScene(path, &s, nullptr);
  ASSERT_FALSE(e) << e.message;
  ASSERT_EQ(s.textures.size(), 1u);
  const Texture& tex = s.textures[0];
  const GridSpec g = grid(s, 64);
  const auto leaves = run(s, g);
  expectExactSurface(s, g, leaves);
  const MeshPart& part = s.parts[0];
  const double h = g.voxel_size;
  int faceCounts[6] = {0, 0, 0, 0, 0, 0};
  int faceGood[6] = {0, 0, 0, 0, 0, 0};
  double faceMean[6][3] = {};
  for (const Leaf& l : leaves) {
    std::uint32_t x, y, z;
    geom::mortonDecode(l.morton, &x, &y, &z);
    const double c[3] = {g.origin[0] + (x + 0.5) * h, g.origin[1] + (y + 0.5) * h, g.origin[2] + (z + 0.5) * h};
    // The face this voxel lies on: keep voxels at least 2 voxels from every other face.
    int axis = -1;
    for (int a = 0; a < 3; ++a) {
      bool interior = true;
      for (int b = 0; b < 3; ++b) {
        if (b != a && std::fabs(c[b]) > 0.5 - 2 * h) interior = false;
      }
      if (interior && std::fabs(c[a]) > 0.5 - h) axis = a;
    }
    if (axis < 0) continue;
    const int face = 2 * axis + (c[axis] > 0 ? 1 : 0);
    // Project onto the face plane, find the triangle containing it, interpolate uv.
    double p[3] = {c[0], c[1], c[2]};
    p[axis] = c[axis] > 0 ? 0.5 : -0.5;
    bool found = false;
    double u = 0, v = 0;
    for (const auto& t : part.triangles) {
      const auto& A = part.positions[t[0]];
      const auto& B = part.positions[t[1]];
      const auto& C = part.positions[t[2]];
      if (std::fabs(A[axis] - p[axis]) > 1e-6 || std::fabs(B[axis] - p[axis]) > 1e-6 ||
          std::fabs(C[axis] - p[axis]) > 1e-6) continue;
      const int i0 = (axis + 1) % 3, i1 = (axis + 2) % 3;
      const double det = (B[i0] - A[i0]) * (C[i1] - A[i1]) - (C[i0] - A[i0]) * (B[i1] - A[i1]);
      const double wb = ((p[i0] - A[i0]) * (C[i1] - A[i1]) - (C[i0] - A[i0]) * (p[i1] - A[i1])) / det;
      const double wc = ((B[i0] - A[i0]) * (p[i1] - A[i1]) - (p[i0] - A[i0]) * (B[i1] - A[i1])) / det;
      if (wb < -1e-9 || wc < -1e-9 || wb + wc > 1 + 1e-9) continue;
      const double wa = 1 - wb - wc;
      u = wa * part.uvs[t[0]][0] + wb * part.uvs[t[1]][0] + wc * part.uvs[t[2]][0];
      v = wa * part.uvs[t[0]][1] + wb * part.uvs[t[1]][1] + wc * part.uvs[t[2]][1];
      found = true;
      break;
    }
    ASSERT_TRUE(found);
    const int tx = wrapNearest(u * tex.width, tex.width, tex.wrap_s);
    const int ty = wrapNearest(v * tex.height, tex.height, tex.wrap_t);
    const std::uint8_t* px = &tex.rgba[(static_cast<std::size_t>(ty) * tex.width + tx) * 4];
    ++faceCounts[face];
    bool good = true;
    for (int k = 0; k < 3; ++k) {
      const double expect = geom::srgbToLinear(px[k]) * s.materials[0].base_color[k];
      faceMean[face][k] += l.color[k];
      if (std::fabs(l.color[k] - expect) > 0.08) good = false;
    }
    faceGood[face] += good;
  }
  for (int f = 0; f < 6; ++f) {
    ASSERT_GT(faceCounts[f], 500) << "face " << f;
    // Nearest vs bilinear differ only along the logo's sharp edges.
    EXPECT_GT(faceGood[f], 0.9 * faceCounts[f]) << "face " << f << ": " << faceGood[f] << "/" << faceCounts[f];
  }
}

TEST(VoxelizeFiles, VertexColouredMeshKeepsItsColours) {
  Scene s;
  Error e = importScene(SVO_ASSIMP_MODELS_DIR "/PLY/float-color.ply", &s, nullptr);
  ASSERT_FALSE(e) << e.message;
  ASSERT_FALSE(s.parts[0].colors.empty());
  BakeOptions o;
  o.resolution = 32;
  svo::format::Tree tree;
  ASSERT_FALSE(bake(o, s, &tree, nullptr, nullptr));
  for (const auto& ld : tree.levels) {
    for (std::size_t i = 0; i < ld.nodeCount(); ++i) {
      EXPECT_EQ(ld.colors[3 * i], 0);
      EXPECT_EQ(ld.colors[3 * i + 1], 0);
      EXPECT_EQ(ld.colors[3 * i + 2], 255);
    }
  }
}

namespace {
std::string base64(const std::vector<std::uint8_t>& in) {
  static const char* tbl = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < in.size(); i += 3) {
    const std::uint32_t b = (std::uint32_t{in[i]} << 16) | (i + 1 < in.size() ? std::uint32_t{in[i + 1]} << 8 : 0) |
                            (i + 2 < in.size() ? in[i + 2] : 0);
    out += tbl[(b >> 18) & 63];
    out += tbl[(b >> 12) & 63];
    out += i + 1 < in.size() ? tbl[(b >> 6) & 63] : '=';
    out += i + 2 < in.size() ? tbl[b & 63] : '=';
  }
  return out;
}
}  // namespace

TEST(VoxelizeFiles, GltfNodeTransformsPlaceMeshes) {
  // One triangle mesh instanced by two nodes: node 0 translated by (10,0,0); node 1 scales its
  // child by 2, the child translates by (0,0,5): world triangle (0,0,10) (2,0,10) (0,2,10).
  std::vector<std::uint8_t> buf;
  const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  buf.resize(sizeof pos);
  std::memcpy(buf.data(), pos, sizeof pos);
  const std::string json = R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0,1]}],
    "nodes":[{"mesh":0,"translation":[10,0,0]},{"scale":[2,2,2],"children":[2]},
             {"mesh":0,"translation":[0,0,5]}],
    "meshes":[{"name":"tri","primitives":[{"attributes":{"POSITION":0}}]}],
    "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}],
    "bufferViews":[{"buffer":0,"byteLength":36}],
    "buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,)" + base64(buf) + R"("}]})";
  char tmpl[] = "/tmp/svo-gltf-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string path = std::string(tmpl) + "/two.gltf";
  {
    FILE* f = std::fopen(path.c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::fwrite(json.data(), 1, json.size(), f);
    std::fclose(f);
  }
  Scene s;
  Error e = importScene(path, &s, nullptr);
  std::remove(path.c_str());
  ASSERT_FALSE(e) << e.message;
  EXPECT_EQ(s.stats.triangles, 2u);
  EXPECT_NEAR(s.bounds_min[0], 0, 1e-6);
  EXPECT_NEAR(s.bounds_max[0], 11, 1e-6);
  EXPECT_NEAR(s.bounds_max[1], 2, 1e-6);
  EXPECT_NEAR(s.bounds_max[2], 10, 1e-6);
  // The same triangles built by hand in world space give the same voxels.
  Scene expect;
  MeshPart p;
  p.positions = {{10, 0, 0}, {11, 0, 0}, {10, 1, 0}, {0, 0, 10}, {2, 0, 10}, {0, 2, 10}};
  p.triangles = {{0, 1, 2}, {3, 4, 5}};
  expect.parts.push_back(p);
  updateBounds(&expect);
  const GridSpec g = grid(s, 32);
  const auto leaves = run(s, g);
  std::set<std::uint64_t> got;
  for (const Leaf& l : leaves) got.insert(l.morton);
  EXPECT_EQ(got, bruteForceCells(expect, g));
}

TEST(VoxelizeFiles, MultiMeshSceneKeepsAllMeshes) {
  Scene s;
  Error e = importScene(SVO_ASSIMP_MODELS_DIR "/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", &s, nullptr);
  ASSERT_FALSE(e) << e.message;
  ASSERT_GT(s.parts.size(), 10u);
  const GridSpec g = grid(s, 128);
  const auto leaves = run(s, g);
  std::set<std::uint64_t> got;
  for (const Leaf& l : leaves) got.insert(l.morton);
  // Every part: the cell of its first triangle's centroid is on.
  for (const MeshPart& part : s.parts) {
    ASSERT_FALSE(part.triangles.empty());
    const auto& t = part.triangles[0];
    geom::Vec3d c{0, 0, 0};
    for (int k = 0; k < 3; ++k) {
      const geom::Vec3d q = toGrid(g, part.positions[t[k]]);
      for (int a = 0; a < 3; ++a) c[a] += q[a] / 3;
    }
    const auto cell = [&](double v) {
      return static_cast<std::uint32_t>(std::clamp(std::floor(v), 0.0, double(g.resolution - 1)));
    };
    EXPECT_TRUE(got.count(geom::mortonEncode(cell(c[0]), cell(c[1]), cell(c[2])))) << part.name;
  }
}
