// The direct surface method against the previous one (OpenVDB meshToVolume) and a brute-force
// SAT voxelizer on the cases the direct method handles differently: triangles exactly on cell
// faces, edges and corners, huge triangles spanning many bricks (with and without OpenVDB's
// subdivision of large triangles in small meshes), slivers, duplicated triangles (distance
// ties) and many small triangles across brick boundaries. Every triangle has its own vertex
// colours, so a different attribute triangle shows as a different colour.
#include <gtest/gtest.h>

#include <cstring>
#include <random>
#include <set>

#include <tbb/task_arena.h>

#include "bake_test_util.h"
#include "svo/bake/voxelize.h"

using namespace svo::bake;
using namespace svo::bake::testutil;

namespace {

using V3 = std::array<float, 3>;

// Adds triangle (a, b, c) with its own vertices and a colour of its own.
void addTriangle(MeshPart* p, const V3& a, const V3& b, const V3& c, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  const auto base = static_cast<std::uint32_t>(p->positions.size());
  for (const V3& v : {a, b, c}) {
    p->positions.push_back(v);
    p->colors.push_back({u(*rng), u(*rng), u(*rng), 1.f});
  }
  p->triangles.push_back({base, base + 1, base + 2});
}

std::vector<Leaf> voxelizeWith(const Scene& s, const GridSpec& g, bool meshToVolume, int threads,
                               VoxelizeStats* st) {
  std::vector<Leaf> leaves;
  VoxelizeOptions o;
  o.mesh_to_volume = meshToVolume;
  tbb::task_arena arena(threads);
  arena.execute([&] {
    Error e = voxelize(s, g, o, &leaves, st);
    EXPECT_FALSE(e) << e.message;
  });
  return leaves;
}

// Same cells, same colours and normals bit for bit as meshToVolume, at 1 and 2 threads; the
// cells are the brute-force set.
void expectSameAsMeshToVolume(const Scene& s, const GridSpec& g) {
  VoxelizeStats sd, so, s1;
  const std::vector<Leaf> direct = voxelizeWith(s, g, false, 2, &sd);
  const std::vector<Leaf> direct1 = voxelizeWith(s, g, false, 1, &s1);
  const std::vector<Leaf> old = voxelizeWith(s, g, true, 2, &so);
  ASSERT_FALSE(direct.empty());
  ASSERT_EQ(direct.size(), old.size());
  ASSERT_EQ(direct.size(), direct1.size());
  std::size_t cells = 0, attributes = 0, threads = 0;
  for (std::size_t i = 0; i < direct.size(); ++i) {
    if (direct[i].morton != old[i].morton) {
      ++cells;
    } else if (std::memcmp(&direct[i].color, &old[i].color, sizeof direct[i].color) != 0 ||
               std::memcmp(&direct[i].normal, &old[i].normal, sizeof direct[i].normal) != 0) {
      ++attributes;
    }
    threads += std::memcmp(&direct[i], &direct1[i], sizeof(Leaf)) != 0;
  }
  EXPECT_EQ(cells, 0u) << "cells differ from meshToVolume's";
  EXPECT_EQ(attributes, 0u) << "attributes differ from meshToVolume's (another triangle)";
  EXPECT_EQ(threads, 0u) << "1 and 2 threads differ";
  EXPECT_EQ(sd.closest_fallbacks, 0u);
  const std::set<std::uint64_t> expected = bruteForceCells(s, g);
  std::set<std::uint64_t> got;
  for (const Leaf& l : direct) got.insert(l.morton);
  EXPECT_EQ(got, expected) << "not the brute-force set";
}

// A grid of h = 1 from the origin: lattice vertices fall exactly on cell corners.
GridSpec unitGrid(Scene* s, std::uint32_t res) {
  updateBounds(s);
  s->bounds_min = {0, 0, 0};
  s->bounds_max = {float(res), float(res), float(res)};
  GridSpec g;
  EXPECT_FALSE(makeGrid(s->bounds_min, s->bounds_max, res, 0, &g));
  EXPECT_EQ(g.voxel_size, 1.0f);
  EXPECT_EQ(g.origin[0], 0.0f);
  return g;
}

}  // namespace

TEST(VoxelizeDirect, LatticeTrianglesOnCellFacesEdgesAndCorners) {
  // Integer and half-integer vertices: triangles in cell faces, edges along cell edges,
  // vertices on corners; 1200 of them (no OpenVDB subdivision) and 60 (subdivision).
  for (const int count : {1200, 60}) {
    std::mt19937 rng(7 + count);
    std::uniform_int_distribution<int> c(0, 64);
    std::uniform_int_distribution<int> axis(0, 3);
    Scene s;
    MeshPart p;
    for (int t = 0; t < count; ++t) {
      V3 v[3];
      for (auto& q : v) q = {0.5f * float(c(rng)), 0.5f * float(c(rng)), 0.5f * float(c(rng))};
      const int a = axis(rng);  // 0..2: flatten onto a lattice plane of that axis
      if (a < 3) v[1][a] = v[2][a] = v[0][a] = std::round(v[0][a]);
      addTriangle(&p, v[0], v[1], v[2], &rng);
    }
    s.parts.push_back(p);
    const GridSpec g = unitGrid(&s, 32);
    expectSameAsMeshToVolume(s, g);
  }
}

TEST(VoxelizeDirect, HugeTrianglesSpanningManyBricks) {
  // Two triangles across the whole 128^3 grid (bricks of 16^3), alone (OpenVDB subdivides
  // them) and among 1500 small ones (it does not).
  for (const bool filler : {false, true}) {
    std::mt19937 rng(11);
    Scene s;
    MeshPart p;
    addTriangle(&p, {0.3f, 0.2f, 1.1f}, {127.6f, 3.7f, 60.2f}, {5.5f, 126.9f, 127.4f}, &rng);
    addTriangle(&p, {127.9f, 127.9f, 0.1f}, {0.2f, 64.3f, 2.0f}, {90.1f, 0.4f, 127.0f}, &rng);
    addTriangle(&p, {0.f, 0.f, 64.f}, {128.f, 0.f, 64.f}, {0.f, 128.f, 64.f}, &rng);  // on faces
    if (filler) {
      std::uniform_real_distribution<float> u(1.f, 127.f), d(-0.7f, 0.7f);
      for (int t = 0; t < 1500; ++t) {
        const V3 a{u(rng), u(rng), u(rng)};
        addTriangle(&p, a, {a[0] + d(rng), a[1] + d(rng), a[2] + d(rng)},
                    {a[0] + d(rng), a[1] + d(rng), a[2] + d(rng)}, &rng);
      }
    }
    s.parts.push_back(p);
    const GridSpec g = unitGrid(&s, 128);
    expectSameAsMeshToVolume(s, g);
  }
}

TEST(VoxelizeDirect, SliversAndNeedles) {
  // Nearly collinear triangles (the plane walk is not used for them) of all lengths, some
  // along the axes, some diagonal, at arbitrary (non-lattice) positions.
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.5f, 63.5f), e(-1e-4f, 1e-4f);
  Scene s;
  MeshPart p;
  for (int t = 0; t < 300; ++t) {
    const V3 a{u(rng), u(rng), u(rng)}, b{u(rng), u(rng), u(rng)};
    const float f = 0.37f;
    V3 m{a[0] + f * (b[0] - a[0]) + e(rng), a[1] + f * (b[1] - a[1]) + e(rng),
         a[2] + f * (b[2] - a[2]) + e(rng)};
    if (t % 3 == 0) {  // axis-aligned needle
      addTriangle(&p, a, {b[0], a[1], a[2]}, {m[0], a[1] + 1e-3f, a[2]}, &rng);
    } else {
      addTriangle(&p, a, b, m, &rng);
    }
  }
  s.parts.push_back(p);
  updateBounds(&s);
  GridSpec g;
  ASSERT_FALSE(makeGrid(s.bounds_min, s.bounds_max, 64, 0, &g));
  expectSameAsMeshToVolume(s, g);
}

TEST(VoxelizeDirect, DuplicatedTrianglesTieOnTheLowestIndex) {
  // Each triangle three times with different colours: equal distances, so the colour must be
  // the first copy's everywhere (OpenVDB's tie rule).
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(2.f, 62.f), d(-3.f, 3.f);
  Scene s;
  MeshPart p;
  for (int t = 0; t < 400; ++t) {
    const V3 a{u(rng), u(rng), u(rng)};
    const V3 b{a[0] + d(rng), a[1] + d(rng), a[2] + d(rng)};
    const V3 c{a[0] + d(rng), a[1] + d(rng), a[2] + d(rng)};
    for (int k = 0; k < 3; ++k) addTriangle(&p, a, b, c, &rng);
  }
  s.parts.push_back(p);
  updateBounds(&s);
  GridSpec g;
  ASSERT_FALSE(makeGrid(s.bounds_min, s.bounds_max, 64, 0, &g));
  expectSameAsMeshToVolume(s, g);
}

TEST(VoxelizeDirect, ClosedMeshesAcrossBricksAndSmallGrids) {
  // A sphere and a box (shared vertices, normals) at grids smaller than, equal to and larger
  // than one brick.
  Scene s = sphereScene(1.0, 40, 80, {0.05, -0.1, 0.02});
  Scene b = boxScene(-0.6f, 0.45f);
  s.parts.push_back(b.parts[0]);
  updateBounds(&s);
  for (const std::uint32_t res : {4u, 16u, 64u, 256u}) {
    GridSpec g;
    ASSERT_FALSE(makeGrid(s.bounds_min, s.bounds_max, res, 0, &g));
    expectSameAsMeshToVolume(s, g);
  }
}
