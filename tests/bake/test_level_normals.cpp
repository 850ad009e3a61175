// The parent-normal rule of levels.h at creases and thin parts: children that face opposite ways
// give one side's normal, not their sideways mean; smooth surfaces keep the plain mean; the
// per-level counters count exactly the nodes they define.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <tuple>
#include <vector>

#include "bake_test_util.h"
#include "svo/bake/import.h"
#include "svo/bake/levels.h"
#include "svo/bake/voxelize.h"
#include "svo/format/format.h"

using namespace svo::bake;
namespace fmt = svo::format;

namespace {

using V3 = std::array<double, 3>;

V3 unit(double x, double y, double z) {
  const double l = std::sqrt(x * x + y * y + z * z);
  return {x / l, y / l, z / l};
}
double dot(const V3& a, const V3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double angleDeg(const V3& a, const V3& b) {
  const double c = dot(a, b) / std::sqrt(dot(a, a) * dot(b, b));
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / 3.14159265358979;
}
V3 decoded(std::uint16_t n) {
  const auto d = fmt::decodeNormalOct16(n);
  return {d[0], d[1], d[2]};
}

// The rule before this change: the normalised plain mean (the first child's normal when it is
// zero).
V3 plainMean(const std::vector<V3>& ns) {
  V3 s{0, 0, 0};
  for (const V3& n : ns)
    for (int a = 0; a < 3; ++a) s[a] += n[a];
  const double l = std::sqrt(dot(s, s));
  if (l < 1e-6 * double(ns.size())) return ns.front();
  return {s[0] / l, s[1] / l, s[2] / l};
}

struct Tree {
  fmt::Tree tree;
  LevelCodes codes;
  std::vector<LevelNormalStats> stats;
};

Tree build(std::vector<Leaf> leaves, std::uint32_t res) {
  std::sort(leaves.begin(), leaves.end(), [](const Leaf& a, const Leaf& b) { return a.morton < b.morton; });
  Tree t;
  const Error e = buildLevels(std::move(leaves), res, &t.tree, &t.codes, nullptr, &t.stats);
  EXPECT_FALSE(e) << e.message;
  return t;
}

Leaf leaf(std::uint32_t x, std::uint32_t y, std::uint32_t z, const V3& n) {
  Leaf l;
  l.morton = geom::mortonEncode(x, y, z);
  l.normal = {float(n[0]), float(n[1]), float(n[2])};
  l.color = {0.5f, 0.5f, 0.5f};
  return l;
}

// Per level (root first), the old rule's normals recomputed from the leaves, keyed by
// (x, y, z) on that level.
using Key = std::tuple<std::uint32_t, std::uint32_t, std::uint32_t>;
std::vector<std::map<Key, V3>> oldRule(const std::vector<Leaf>& leaves, std::uint32_t n) {
  std::vector<std::map<Key, V3>> out(n + 1);
  for (const Leaf& l : leaves) {
    std::uint32_t x, y, z;
    geom::mortonDecode(l.morton, &x, &y, &z);
    out[n][{x, y, z}] = {l.normal[0], l.normal[1], l.normal[2]};
  }
  for (std::uint32_t l = n; l-- > 0;) {
    std::map<Key, std::map<unsigned, V3>> bySlot;  // children in slot order (not (x, y, z) order)
    for (const auto& [k, v] : out[l + 1]) {
      const auto [x, y, z] = k;
      bySlot[{x / 2, y / 2, z / 2}][(x & 1) | (y & 1) << 1 | (z & 1) << 2] = v;
    }
    for (const auto& [k, slots] : bySlot) {
      std::vector<V3> ns;
      for (const auto& [s, v] : slots) ns.push_back(v);
      out[l][k] = plainMean(ns);
    }
  }
  return out;
}

// Per non-leaf level: nodes whose stored normal is more than `limit` degrees from every real
// child's stored normal (a normal no child has).
std::vector<std::size_t> sidewaysCounts(const fmt::Tree& tree, const LevelCodes& codes, double limit) {
  std::vector<std::size_t> out;
  for (std::size_t l = 0; l + 1 < tree.levels.size(); ++l) {
    std::size_t count = 0;
    const auto& cc = codes[l + 1];
    for (std::size_t i = 0; i < codes[l].size(); ++i) {
      const V3 pn = decoded(tree.levels[l].normals[i]);
      double nearest = 180;
      for (auto it = std::lower_bound(cc.begin(), cc.end(), codes[l][i] << 3);
           it != cc.end() && (*it >> 3) == codes[l][i]; ++it)
        nearest = std::min(nearest, angleDeg(pn, decoded(tree.levels[l + 1].normals[std::size_t(it - cc.begin())])));
      count += nearest > limit;
    }
    out.push_back(count);
  }
  return out;
}

// A thin wedge (a crack's two walls, or a knife's edge): faces z = +-s (x + 1) over
// x, y in [-1, 1], s = tan(tilt); the top one faces up, the bottom one down; their normals are
// 180 - 2 tilt degrees apart and their mean points along -x, away from both.
Scene wedgeScene(double tiltDeg) {
  const float s = float(std::tan(tiltDeg * 3.14159265358979 / 180.0));
  Scene sc;
  MeshPart p;
  p.positions = {{-1, -1, 0}, {1, -1, 2 * s}, {1, 1, 2 * s}, {-1, 1, 0},  // top
                 {1, -1, -2 * s}, {1, 1, -2 * s}};                          // bottom (shares the edge)
  p.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 5}, {0, 5, 4}};
  p.name = "wedge";
  sc.parts.push_back(p);
  testutil::updateBounds(&sc);
  return sc;
}

}  // namespace

TEST(LevelNormals, OppositeSidesGiveOneSide) {
  // One parent: four children on each face of a 10-degree wedge. The plain mean is (1, 0, 0),
  // 80 degrees from both faces.
  const V3 top = unit(std::sin(0.1745), 0, std::cos(0.1745)), bottom = {top[0], 0, -top[2]};
  std::vector<Leaf> leaves;
  for (unsigned s = 0; s < 8; ++s) leaves.push_back(leaf(s & 1, (s >> 1) & 1, s >> 2, (s >> 2) ? top : bottom));
  EXPECT_GT(angleDeg(plainMean({bottom, top}), top), 75.0);
  Tree t = build(leaves, 2);
  const V3 got = decoded(t.tree.levels[0].normals[0]);
  EXPECT_LT(angleDeg(got, bottom), 1.0);  // equal sets: the first in slot order (slot 0: bottom)
  EXPECT_EQ(t.stats[0].disagreeing, 1u);
  EXPECT_EQ(t.stats[0].clustered, 1u);

  // Three on top, four below and a rim child facing +x (within 90 degrees of both faces): the
  // bottom four and the rim, 13 degrees from the bottom face; the plain mean is 56 degrees off.
  leaves.clear();
  for (unsigned s = 0; s < 8; ++s) {
    const V3 n = s == 7 ? V3{1, 0, 0} : (s >> 2) ? top : bottom;
    leaves.push_back(leaf(s & 1, (s >> 1) & 1, s >> 2, n));
  }
  t = build(leaves, 2);
  const V3 got2 = decoded(t.tree.levels[0].normals[0]);
  std::vector<V3> all;
  for (const Leaf& l : leaves) all.push_back({l.normal[0], l.normal[1], l.normal[2]});
  EXPECT_GT(std::min(angleDeg(plainMean(all), top), angleDeg(plainMean(all), bottom)), 55.0);
  EXPECT_LT(angleDeg(got2, bottom), 20.0);
  EXPECT_EQ(t.stats[0].clustered, 1u);
}

TEST(LevelNormals, CountersOnConstructedTree) {
  // Res 4, three level-1 parents:
  //   A (0,0,0): +z and -z children: disagreeing, clustered (takes +z, slot 0).
  //   B (1,0,0): two children 100 degrees apart, mean 50 degrees from each and 0.64 long:
  //              disagreeing, not clustered (a crease, not opposite sides).
  //   C (0,1,0): three children within 30 degrees: neither.
  // The root's children A (+z), B (+x), C (about +x): pairwise within 90 degrees: neither.
  const double c50 = std::cos(50 * 3.14159265358979 / 180), s50 = std::sin(50 * 3.14159265358979 / 180);
  std::vector<Leaf> leaves = {
      leaf(0, 0, 0, {0, 0, 1}),       leaf(1, 1, 1, {0, 0, -1}),       // A
      leaf(2, 0, 0, {c50, s50, 0}),   leaf(3, 0, 1, {c50, -s50, 0}),   // B
      leaf(0, 2, 0, {1, 0, 0}),       leaf(1, 2, 0, unit(1, 0.5, 0)),  // C
      leaf(0, 3, 1, unit(1, 0, 0.5)),
  };
  const Tree t = build(leaves, 4);
  ASSERT_EQ(t.stats.size(), 3u);
  EXPECT_EQ(t.stats[2].disagreeing, 0u);  // leaves
  EXPECT_EQ(t.stats[2].clustered, 0u);
  EXPECT_EQ(t.stats[1].disagreeing, 2u);
  EXPECT_EQ(t.stats[1].clustered, 1u);
  EXPECT_EQ(t.stats[0].disagreeing, 0u);
  EXPECT_EQ(t.stats[0].clustered, 0u);
  const fmt::LevelData& l1 = t.tree.levels[1];
  ASSERT_EQ(l1.nodeCount(), 3u);
  // Morton order: A (code 0), B (code 1), C (code 2).
  EXPECT_LT(angleDeg(decoded(l1.normals[0]), {0, 0, 1}), 1.0);
  EXPECT_LT(angleDeg(decoded(l1.normals[1]), {1, 0, 0}), 1.0);  // B keeps the plain mean
}

TEST(LevelNormals, ThinWedgeHasNoSidewaysParent) {
  // Baked: the two faces of a 3-degree wedge, thinner than a voxel near its closed edge, meet in
  // coarse cells. Every parent's normal must be near one of the faces (the old rule's is
  // sideways in some), and the counters count the parents that saw both faces.
  const double tilt = 3.0;
  const Scene sc = wedgeScene(tilt);
  const double t = tilt * 3.14159265358979 / 180;
  const V3 top = {-std::sin(t), 0, std::cos(t)}, bottom = {-std::sin(t), 0, -std::cos(t)};
  for (std::uint32_t res : {32u, 64u}) {
    GridSpec g;
    ASSERT_FALSE(makeGrid(sc.bounds_min, sc.bounds_max, res, 0, &g));
    std::vector<Leaf> leaves;
    VoxelizeStats st;
    ASSERT_FALSE(voxelize(sc, g, VoxelizeOptions{}, &leaves, &st));
    std::uint32_t n = 0;
    while ((1u << n) < res) ++n;
    const auto old = oldRule(leaves, n);
    const Tree tr = build(leaves, res);
    std::size_t oldSideways = 0, newSideways = 0;
    for (std::uint32_t l = 0; l < n; ++l) {
      const fmt::LevelData& ld = tr.tree.levels[l];
      std::uint64_t bothFaces = 0;
      for (std::size_t i = 0; i < ld.nodeCount(); ++i) {
        std::uint32_t x, y, z;
        geom::mortonDecode(tr.codes[l][i], &x, &y, &z);
        const V3 o = old[l].at({x, y, z}), got = decoded(ld.normals[i]);
        oldSideways += std::min(angleDeg(o, top), angleDeg(o, bottom)) > 30;
        const double off = std::min(angleDeg(got, top), angleDeg(got, bottom));
        newSideways += off > 30;
        EXPECT_LT(off, 10.0) << "res " << res << " level " << l << " node (" << x << "," << y << "," << z << ")";
        // Both faces among the node's children (the faces are 174 degrees apart, and every
        // child has one face's normal within 10 degrees, checked at its level).
        bool up = false, down = false;
        const fmt::LevelData& cd = tr.tree.levels[l + 1];
        const auto& cc = tr.codes[l + 1];
        for (auto it = std::lower_bound(cc.begin(), cc.end(), tr.codes[l][i] << 3);
             it != cc.end() && (*it >> 3) == tr.codes[l][i]; ++it) {
          (dot(decoded(cd.normals[std::size_t(it - cc.begin())]), top) > 0 ? up : down) = true;
        }
        bothFaces += up && down;
      }
      EXPECT_EQ(tr.stats[l].disagreeing, bothFaces) << "res " << res << " level " << l;
    }
    EXPECT_GT(oldSideways, 0u) << "res " << res << ": the case does not show the old rule's flaw";
    EXPECT_EQ(newSideways, 0u);
    std::uint64_t disagreeing = 0;
    for (const auto& s : tr.stats) disagreeing += s.disagreeing;
    EXPECT_GT(disagreeing, 0u);
  }
}

TEST(LevelNormals, SmoothSphereKeepsThePlainMean) {
  // A smooth sphere: wherever a node is small against the sphere its children agree and the
  // normal is the old rule's; only the few nodes near the root (whose children span whole
  // octants) may differ, and no node's children face opposite ways below level 2.
  const Scene sc = testutil::sphereScene(1.0, 48, 96);
  const std::uint32_t res = 64, n = 6;
  GridSpec g;
  ASSERT_FALSE(makeGrid(sc.bounds_min, sc.bounds_max, res, 0, &g));
  std::vector<Leaf> leaves;
  VoxelizeStats st;
  ASSERT_FALSE(voxelize(sc, g, VoxelizeOptions{}, &leaves, &st));
  const auto old = oldRule(leaves, n);
  const Tree tr = build(leaves, res);
  std::size_t changed = 0, nodes = 0;
  for (std::uint32_t l = 0; l <= n; ++l) {
    const fmt::LevelData& ld = tr.tree.levels[l];
    for (std::size_t i = 0; i < ld.nodeCount(); ++i) {
      std::uint32_t x, y, z;
      geom::mortonDecode(tr.codes[l][i], &x, &y, &z);
      const double a = angleDeg(old[l].at({x, y, z}), decoded(ld.normals[i]));
      if (l >= 2) {
        EXPECT_LT(a, 1.0) << "level " << l << " node (" << x << "," << y << "," << z << ")";
      }
      changed += a > 1.0;
      ++nodes;
    }
    if (l >= 2) {
      EXPECT_EQ(tr.stats[l].clustered, 0u) << "level " << l;
    }
  }
  EXPECT_LE(changed, 9u) << "of " << nodes;  // at most the root and its 8 children
}

TEST(LevelNormals, EngineThinWallsHaveNoSidewaysParent) {
  // 2CylinderEngine (assimp-testmodels): thin walls and tubes. The old rule gives parents whose
  // normal is more than 65 degrees from every child's; the new one none (by construction some
  // child of a node is within 60 degrees of its normal, up to quantisation; docs/BAKE.md).
  Scene sc;
  const Error ie = importScene(SVO_ASSIMP_MODELS_DIR "/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", &sc);
  ASSERT_FALSE(ie) << ie.message;
  const std::uint32_t res = 64, n = 6;
  GridSpec g;
  ASSERT_FALSE(makeGrid(sc.bounds_min, sc.bounds_max, res, 0, &g));
  std::vector<Leaf> leaves;
  VoxelizeStats st;
  ASSERT_FALSE(voxelize(sc, g, VoxelizeOptions{}, &leaves, &st));
  // The old rule's tree: the same leaves, every parent the plain mean.
  const auto old = oldRule(leaves, n);
  const Tree tr = build(leaves, res);
  fmt::Tree oldTree = tr.tree;
  for (std::uint32_t l = 0; l < n; ++l)
    for (std::size_t i = 0; i < tr.codes[l].size(); ++i) {
      std::uint32_t x, y, z;
      geom::mortonDecode(tr.codes[l][i], &x, &y, &z);
      const V3 o = old[l].at({x, y, z});
      oldTree.levels[l].normals[i] = fmt::encodeNormalOct16(float(o[0]), float(o[1]), float(o[2]));
    }
  std::size_t oldTotal = 0, clustered = 0;
  for (std::size_t c : sidewaysCounts(oldTree, tr.codes, 65)) oldTotal += c;
  for (std::size_t c : sidewaysCounts(tr.tree, tr.codes, 65)) EXPECT_EQ(c, 0u);
  for (const auto& s : tr.stats) clustered += s.clustered;
  EXPECT_GT(oldTotal, 0u) << "the mesh does not show the old rule's flaw at this resolution";
  EXPECT_GT(clustered, oldTotal);
}
