// Levels, redundant nodes and fade directions against independent brute-force computations.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>
#include <tuple>
#include <unordered_set>

#include "bake_test_util.h"
#include "svo/bake/bake.h"
#include "svo/bake/import.h"
#include "svo/bake/levels.h"
#include "svo/format/format.h"

using namespace svo::bake;
namespace fmt = svo::format;

namespace {

struct Key {
  std::uint32_t level, x, y, z;
  bool operator<(const Key& o) const {
    return std::tie(level, x, y, z) < std::tie(o.level, o.x, o.y, o.z);
  }
};

std::vector<Leaf> randomLeaves(std::mt19937& rng, std::uint32_t res, double density) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<Leaf> leaves;
  for (std::uint32_t z = 0; z < res; ++z)
    for (std::uint32_t y = 0; y < res; ++y)
      for (std::uint32_t x = 0; x < res; ++x) {
        if (u(rng) >= density) continue;
        Leaf l;
        l.morton = geom::mortonEncode(x, y, z);
        l.color = {u(rng), u(rng), u(rng)};
        std::array<float, 3> n{u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f};
        const float len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) + 1e-3f;
        l.normal = {n[0] / len, n[1] / len, n[2] / len};
        const float l2 = std::sqrt(l.normal[0] * l.normal[0] + l.normal[1] * l.normal[1] + l.normal[2] * l.normal[2]);
        for (auto& c : l.normal) c /= l2;
        leaves.push_back(l);
      }
  std::sort(leaves.begin(), leaves.end(), [](const Leaf& a, const Leaf& b) { return a.morton < b.morton; });
  return leaves;
}

std::uint32_t log2u(std::uint32_t r) {
  std::uint32_t n = 0;
  while ((1u << n) < r) ++n;
  return n;
}

double angleDeg(const std::array<float, 3>& a, const std::array<double, 3>& b) {
  const double bl = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
  const double c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / bl;
  return std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / 3.14159265358979;
}

// levels.h's parent normal by brute force: the normalised mean of `ns` (unit normals, slot
// order), unless two are more than 90 degrees apart and the mean is short (< 0.5 per child) or
// some normal is more than 90 degrees from it; then the normalised mean of the largest subset
// with no pair more than 90 degrees apart (ties: the larger sum of its pairwise dot products,
// then the first subset listed by ascending bit mask).
std::array<double, 3> bruteParentNormal(const std::vector<std::array<double, 3>>& ns) {
  auto dot = [](const std::array<double, 3>& a, const std::array<double, 3>& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  };
  auto sumOf = [&](unsigned subset) {
    std::array<double, 3> s{0, 0, 0};
    for (std::size_t j = 0; j < ns.size(); ++j)
      if (subset >> j & 1)
        for (int a = 0; a < 3; ++a) s[a] += ns[j][a];
    return s;
  };
  const unsigned all = (1u << ns.size()) - 1;
  const std::array<double, 3> s = sumOf(all);
  bool opposite = false, outlier = false;
  for (std::size_t j = 0; j < ns.size(); ++j) {
    outlier = outlier || dot(ns[j], s) < 0;
    for (std::size_t m = 0; m < ns.size(); ++m) opposite = opposite || dot(ns[j], ns[m]) < 0;
  }
  const double len = std::sqrt(dot(s, s));
  std::array<double, 3> best = s;
  if (opposite && (len < 0.5 * double(ns.size()) || outlier)) {
    struct Cand {
      unsigned subset;
      int size;
      double pairDots;  // sum over its pairs j < m of dot(n_j, n_m)
    };
    std::vector<Cand> coherent;
    for (unsigned subset = 1; subset <= all; ++subset) {
      bool ok = true;
      double pd = 0;
      for (std::size_t j = 0; j < ns.size(); ++j)
        for (std::size_t m = j + 1; m < ns.size(); ++m)
          if ((subset >> j & 1) && (subset >> m & 1)) {
            ok = ok && dot(ns[j], ns[m]) >= 0;
            pd += dot(ns[j], ns[m]);
          }
      if (ok) coherent.push_back({subset, __builtin_popcount(subset), pd});
    }
    // Stable: equal (size, pair dots) keep ascending mask order.
    std::stable_sort(coherent.begin(), coherent.end(), [](const Cand& a, const Cand& b) {
      return a.size != b.size ? a.size > b.size : a.pairDots > b.pairDots;
    });
    best = sumOf(coherent.front().subset);
  }
  const double bl = std::sqrt(dot(best, best));
  for (auto& a : best) a /= bl;
  return best;
}

// Brute-force fade direction: every candidate cell by explicit coordinates, looked up in a hash
// set of real nodes, sorted by (sibling first, distance, table index).
// Siblings count as real where `mask` (the parent's child mask) says so.
std::uint8_t bruteFade(const std::unordered_set<std::uint64_t>& real, std::uint32_t childLevel,
                       std::uint32_t px, std::uint32_t py, std::uint32_t pz, unsigned slot,
                       std::uint8_t mask) {
  const long size = 1L << childLevel;
  const long c[3] = {2L * px + (slot & 1), 2L * py + ((slot >> 1) & 1), 2L * pz + ((slot >> 2) & 1)};
  const int s[3] = {(slot & 1) ? -1 : 1, (slot & 2) ? -1 : 1, (slot & 4) ? -1 : 1};
  // Index order of the table: x, y, z, xy, xz, yz, xyz.
  const int axes[7][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {1, 1, 0}, {1, 0, 1}, {0, 1, 1}, {1, 1, 1}};
  struct Cand {
    int group;  // 0 sibling, 1 neighbouring parent
    double dist;
    int index;
  };
  std::vector<Cand> found;
  for (int g = 0; g < 2; ++g) {
    for (int k = 0; k < 7; ++k) {
      long q[3];
      bool inside = true;
      for (int a = 0; a < 3; ++a) {
        q[a] = c[a] + (g == 0 ? 1 : -1) * s[a] * axes[k][a];
        if (q[a] < 0 || q[a] >= size) inside = false;
      }
      if (!inside) continue;
      // Sibling candidates must share the parent; neighbouring-parent ones must not.
      const bool sibling = (q[0] >> 1) == px && (q[1] >> 1) == py && (q[2] >> 1) == pz;
      EXPECT_EQ(sibling, g == 0);
      const std::uint64_t key = (std::uint64_t{childLevel} << 56) | (std::uint64_t(q[2]) << 36) |
                                (std::uint64_t(q[1]) << 18) | std::uint64_t(q[0]);
      const unsigned qslot = unsigned(q[0] & 1) | unsigned(q[1] & 1) << 1 | unsigned(q[2] & 1) << 2;
      if (sibling ? ((mask >> qslot) & 1) != 0 : real.count(key) != 0) {
        found.push_back({g, std::sqrt(double(axes[k][0] + axes[k][1] + axes[k][2])), g * 7 + k});
      }
    }
  }
  if (found.empty()) return fmt::kFadeInPlace;
  std::sort(found.begin(), found.end(), [](const Cand& a, const Cand& b) {
    return std::tie(a.group, a.dist, a.index) < std::tie(b.group, b.dist, b.index);
  });
  return static_cast<std::uint8_t>(found.front().index);
}

}  // namespace

TEST(Levels, ParentsAreMeansOfRealChildren) {
  std::mt19937 rng(3);
  for (double density : {0.02, 0.2, 0.7}) {
    const std::uint32_t res = 16, n = log2u(res);
    const std::vector<Leaf> leaves = randomLeaves(rng, res, density);
    ASSERT_FALSE(leaves.empty());
    fmt::Tree tree;
    LevelCodes codes;
    ASSERT_FALSE(buildLevels(leaves, res, &tree, &codes, nullptr));
    ASSERT_EQ(tree.levels.size(), n + 1);
    ASSERT_EQ(tree.levels[0].nodeCount(), 1u);
    ASSERT_EQ(tree.levels[n].nodeCount(), leaves.size());

    // Brute force: full-precision attributes per (level, x, y, z), children averaged.
    std::map<Key, std::pair<std::array<double, 3>, std::array<double, 3>>> cur;
    for (const Leaf& l : leaves) {
      Key k{n, 0, 0, 0};
      geom::mortonDecode(l.morton, &k.x, &k.y, &k.z);
      cur[k] = {{l.color[0], l.color[1], l.color[2]}, {l.normal[0], l.normal[1], l.normal[2]}};
    }
    std::map<Key, std::pair<std::array<double, 3>, std::array<double, 3>>> all = cur;
    for (std::uint32_t l = n; l-- > 0;) {
      // Children keyed by slot (x | y<<1 | z<<2), so that they are in slot order.
      std::map<Key, std::map<unsigned, std::pair<std::array<double, 3>, std::array<double, 3>>>> groups;
      for (const auto& [k, v] : cur)
        groups[Key{l, k.x / 2, k.y / 2, k.z / 2}][(k.x & 1) | (k.y & 1) << 1 | (k.z & 1) << 2] = v;
      cur.clear();
      for (const auto& [k, vs] : groups) {
        std::array<double, 3> c{0, 0, 0};
        std::vector<std::array<double, 3>> ns;
        for (const auto& [slot, v] : vs) {
          for (int a = 0; a < 3; ++a) c[a] += v.first[a] / double(vs.size());
          ns.push_back(v.second);
        }
        cur[k] = {c, bruteParentNormal(ns)};  // children carry unit normals into the next level
      }
      all.insert(cur.begin(), cur.end());
    }
    for (std::uint32_t l = 0; l <= n; ++l) {
      const fmt::LevelData& ld = tree.levels[l];
      ASSERT_TRUE(std::is_sorted(codes[l].begin(), codes[l].end()));
      std::size_t count = 0;
      for (const auto& [k, v] : all) count += k.level == l;
      ASSERT_EQ(ld.nodeCount(), count) << "level " << l;
      for (std::size_t i = 0; i < ld.nodeCount(); ++i) {
        Key k{l, 0, 0, 0};
        geom::mortonDecode(codes[l][i], &k.x, &k.y, &k.z);
        auto it = all.find(k);
        ASSERT_NE(it, all.end());
        for (int a = 0; a < 3; ++a) {
          const int expect = geom::linearToSrgb8(float(it->second.first[a]));
          EXPECT_LE(std::abs(int(ld.colors[3 * i + a]) - expect), 1);
        }
        const auto dn = fmt::decodeNormalOct16(ld.normals[i]);
        EXPECT_LT(angleDeg(dn, it->second.second), 2.0) << "level " << l;
        if (l < n) {
          // Mask bit k set exactly where the child in slot k exists.
          for (unsigned slot = 0; slot < 8; ++slot) {
            const Key ck{l + 1, 2 * k.x + (slot & 1), 2 * k.y + ((slot >> 1) & 1), 2 * k.z + ((slot >> 2) & 1)};
            EXPECT_EQ(((ld.masks[i] >> slot) & 1) != 0, all.count(ck) != 0);
          }
          // From the stored bytes: parent = linear mean of the children within quantisation.
          std::uint64_t first = 0;
          for (std::size_t j = 0; j < i; ++j) first += unsigned(__builtin_popcount(ld.masks[j]));
          const unsigned kids = unsigned(__builtin_popcount(ld.masks[i]));
          for (int a = 0; a < 3; ++a) {
            double mean = 0;
            for (unsigned j = 0; j < kids; ++j)
              mean += geom::srgbToLinear(tree.levels[l + 1].colors[3 * (first + j) + a]) / double(kids);
            EXPECT_NEAR(geom::srgbToLinear(ld.colors[3 * i + a]), mean, 0.008);
          }
        }
      }
    }
  }
}

TEST(Levels, OppositeNormalsFallBackToFirstChild) {
  std::vector<Leaf> leaves(2);
  leaves[0].morton = geom::mortonEncode(0, 0, 0);
  leaves[0].normal = {1, 0, 0};
  leaves[1].morton = geom::mortonEncode(1, 0, 0);
  leaves[1].normal = {-1, 0, 0};
  fmt::Tree tree;
  LevelCodes codes;
  ASSERT_FALSE(buildLevels(leaves, 2, &tree, &codes, nullptr));
  EXPECT_EQ(tree.levels[0].normals[0], fmt::encodeNormalOct16(1, 0, 0));
}

TEST(Levels, RejectsBadLeaves) {
  fmt::Tree tree;
  LevelCodes codes;
  std::vector<Leaf> leaves(2);
  leaves[0].morton = 5;
  leaves[1].morton = 3;  // out of order
  EXPECT_EQ(buildLevels(leaves, 4, &tree, &codes, nullptr).code, ErrorCode::InvalidArgument);
  leaves[1].morton = 64;  // outside a 4^3 grid
  EXPECT_EQ(buildLevels(leaves, 4, &tree, &codes, nullptr).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(buildLevels({}, 4, &tree, &codes, nullptr).code, ErrorCode::InvalidArgument);
  EXPECT_EQ(buildLevels(leaves, 6, &tree, &codes, nullptr).code, ErrorCode::InvalidArgument);
}

TEST(Fade, MatchesBruteForceOnRandomTrees) {
  std::mt19937 rng(11);
  std::size_t outer = 0, inPlace = 0;
  for (int trial = 0; trial < 24; ++trial) {
    const std::uint32_t res = trial % 3 == 0 ? 8 : 16, n = log2u(res);
    const double density = std::array<double, 4>{0.01, 0.05, 0.3, 0.8}[trial % 4];
    std::vector<Leaf> leaves = randomLeaves(rng, res, density);
    if (leaves.empty()) continue;
    fmt::Tree tree;
    LevelCodes codes;
    ASSERT_FALSE(buildLevels(leaves, res, &tree, &codes, nullptr));
    ASSERT_FALSE(computeFadeDirections(codes, &tree, nullptr));
    tree.levels.back().fade.clear();
    fmt::Error fe = fmt::checkTree(tree);
    ASSERT_FALSE(fe) << fe.message;
    std::unordered_set<std::uint64_t> real;
    for (std::uint32_t l = 0; l <= n; ++l)
      for (std::uint64_t c : codes[l]) {
        std::uint32_t x, y, z;
        geom::mortonDecode(c, &x, &y, &z);
        real.insert((std::uint64_t{l} << 56) | (std::uint64_t(z) << 36) | (std::uint64_t(y) << 18) | x);
      }
    for (std::uint32_t l = 0; l < n; ++l) {
      const fmt::LevelData& ld = tree.levels[l];
      // Redundant count = 8 * nodes - next level's nodes.
      ASSERT_EQ(ld.fade.size(), 8 * ld.nodeCount() - tree.levels[l + 1].nodeCount());
      std::size_t o = 0;
      for (std::size_t i = 0; i < ld.nodeCount(); ++i) {
        std::uint32_t x, y, z;
        geom::mortonDecode(codes[l][i], &x, &y, &z);
        for (unsigned slot = 0; slot < 8; ++slot) {
          if (ld.masks[i] & (1u << slot)) continue;
          ASSERT_LT(o, ld.fade.size());
          EXPECT_EQ(int(ld.fade[o]), int(bruteFade(real, l + 1, x, y, z, slot, ld.masks[i])))
              << "level " << l << " node " << i << " slot " << slot;
          // Format 1.2 stores nothing: the format's mask rule must give the same index.
          EXPECT_EQ(int(ld.fade[o]), int(fmt::maskFadeIndex(ld.masks[i], slot)));
          ++o;
        }
        // Sub-masks (as if some children were absent) reach the neighbouring-parent candidates
        // 7..13 and the in-place fallback 14, which full trees never need.
        const auto sub = static_cast<std::uint8_t>(ld.masks[i] & rng());
        for (unsigned slot = 0; slot < 8; ++slot) {
          if (sub & (1u << slot)) continue;
          const int got = fadeDirection(l, codes[l][i], sub, slot, codes[l + 1]);
          EXPECT_EQ(got, int(bruteFade(real, l + 1, x, y, z, slot, sub)));
          outer += got >= 7 && got < 14;
          inPlace += got == 14;
        }
      }
    }
  }
  EXPECT_GT(outer, 0u);
  EXPECT_GT(inPlace, 0u);
}

TEST(Fade, HandPickedCases) {
  EXPECT_EQ(fadeDirection(0, 0, 0x00, 3, {}), svo::format::kFadeInPlace);
  // Two leaves in one 2^3 parent at res 2: slot 0 and slot 7 exist.
  std::vector<Leaf> leaves(2);
  leaves[0].morton = 0;
  leaves[1].morton = 7;
  fmt::Tree tree;
  LevelCodes codes;
  ASSERT_FALSE(buildLevels(leaves, 2, &tree, &codes, nullptr));
  ASSERT_FALSE(computeFadeDirections(codes, &tree, nullptr));
  // Missing slots 1..6 (inward signs s_a = c_a ? -1 : +1):
  //   slot 1: +x -> slot 0 real: 0.   slot 2: +x -> 3 no, +y -> 0 real: 1.
  //   slot 3: +x -> 2, +y -> 1 no, +z -> 7 real: 2.   slot 4: +x -> 5, +y -> 6 no, +z -> 0: 2.
  //   slot 5: +x -> 4 no, +y -> 7 real: 1.   slot 6: +x -> 7 real: 0.
  const std::vector<std::uint8_t> expect = {0, 1, 2, 2, 1, 0};
  EXPECT_EQ(tree.levels[0].fade, expect);
  // A lone leaf in slot 0 is every other slot's sibling at offset = that slot's axes (a node
  // with any real child always has a sibling candidate, so 7..14 only arise through masks
  // passed to fadeDirection directly, as below).
  leaves.resize(1);
  ASSERT_FALSE(buildLevels(leaves, 2, &tree, &codes, nullptr));
  ASSERT_FALSE(computeFadeDirections(codes, &tree, nullptr));
  EXPECT_EQ(tree.levels[0].fade, (std::vector<std::uint8_t>{0, 1, 3, 2, 4, 5, 6}));
  // Res 4: leaves (1,0,0) and (3,0,0); level-1 parents (0,0,0) and (1,0,0), each with slot 1.
  leaves.resize(2);
  leaves[0].morton = geom::mortonEncode(1, 0, 0);
  leaves[1].morton = geom::mortonEncode(3, 0, 0);
  ASSERT_FALSE(buildLevels(leaves, 4, &tree, &codes, nullptr));
  ASSERT_FALSE(computeFadeDirections(codes, &tree, nullptr));
  // Parent (0,0,0), missing slot 3 = cell (1,1,0): +x -> slot 2 no, +y (s_y = -1) -> slot 1: 1.
  EXPECT_EQ(fadeDirection(1, geom::mortonEncode(0, 0, 0), 0x02, 3, codes[2]), 1);
  // Missing slot 2 = (0,1,0) of parent (0,0,0): siblings: x -> (1,1,0) no; -y -> (0,0,0) no;
  // z -> (0,1,1) no; xy -> (1,0,0) yes: index 3.
  EXPECT_EQ(fadeDirection(1, geom::mortonEncode(0, 0, 0), 0x02, 2, codes[2]), 3);
  // With a mask that pretends parent (1,0,0) has no child, its slot 0 = cell (2,0,0) finds the
  // neighbouring parent's cell (1,0,0) at -s_x = -x: index 7. In the +y / +z / corner
  // directions the cells are empty or outside the grid.
  EXPECT_EQ(fadeDirection(1, geom::mortonEncode(1, 0, 0), 0x00, 0, codes[2]), 7);
}

TEST(Fade, CancelledProgressStops) {
  std::mt19937 rng(5);
  std::vector<Leaf> leaves = randomLeaves(rng, 16, 0.3);
  fmt::Tree tree;
  LevelCodes codes;
  ASSERT_FALSE(buildLevels(leaves, 16, &tree, &codes, nullptr));
  std::atomic<bool> flag{true};
  Progress p;
  p.setCancelFlag(&flag);
  EXPECT_EQ(computeFadeDirections(codes, &tree, &p).code, ErrorCode::Cancelled);
  EXPECT_EQ(buildLevels(leaves, 16, &tree, &codes, &p).code, ErrorCode::Cancelled);
}

// What the bake stored before format 1.2 (computeFadeDirections on the baked tree, codes from
// its masks: a child's Morton code is its parent's times 8 plus the slot) equals the format's
// mask rule on every redundant slot of real bakes, and the written file has no Fade section.
TEST(Fade, BakedTreesGetTheMaskRule) {
  using svo::bake::testutil::boxScene;
  using svo::bake::testutil::sphereScene;
  std::vector<std::pair<std::string, Scene>> scenes;
  scenes.emplace_back("sphere", sphereScene(1.0, 16, 32, {0.1, -0.2, 0.3}));
  scenes.emplace_back("box", boxScene({-0.6f, -0.43f, -0.31f}, {0.6f, 0.47f, 0.29f}));
  for (const char* mesh : {"/PLY/Wuson.ply", "/OBJ/spider.obj"}) {
    Scene m;
    if (!importScene(std::string(SVO_ASSIMP_MODELS_DIR) + mesh, &m, nullptr)) scenes.emplace_back(mesh, std::move(m));
  }
  std::uint64_t slots = 0;
  for (const auto& [name, scene] : scenes) {
    SCOPED_TRACE(name);
    BakeOptions o;
    o.resolution = 64;
    fmt::Tree tree;
    ASSERT_FALSE(bake(o, scene, &tree, nullptr, nullptr));
    for (const auto& d : tree.levels) EXPECT_TRUE(d.fade.empty());
    LevelCodes codes(tree.levels.size());
    codes[0] = {0};
    for (std::size_t l = 0; l + 1 < tree.levels.size(); ++l)
      for (std::size_t i = 0; i < codes[l].size(); ++i)
        for (unsigned slot = 0; slot < 8; ++slot)
          if (tree.levels[l].masks[i] & (1u << slot)) codes[l + 1].push_back(codes[l][i] * 8 + slot);
    fmt::Tree old = tree;
    ASSERT_FALSE(computeFadeDirections(codes, &old, nullptr));
    for (std::size_t l = 0; l + 1 < old.levels.size(); ++l) {
      const fmt::LevelData& d = old.levels[l];
      std::size_t k = 0;
      for (std::size_t i = 0; i < d.masks.size(); ++i)
        for (unsigned slot = 0; slot < 8; ++slot)
          if (!(d.masks[i] & (1u << slot))) {
            ASSERT_EQ(int(d.fade[k++]), int(fmt::maskFadeIndex(d.masks[i], slot)));
          }
      slots += k;
    }
    EXPECT_FALSE(fmt::hasOwnFadeValues(old));
    std::vector<std::uint8_t> bytes;
    ASSERT_FALSE(fmt::serialize(tree, &bytes));
    fmt::View v;
    ASSERT_FALSE(fmt::View::parse(bytes.data(), bytes.size(), &v));
    EXPECT_EQ(v.header().version_minor, fmt::kVersionMinor);
    for (const fmt::SectionEntry& e : v.sections()) EXPECT_NE(e.type, static_cast<std::uint32_t>(fmt::SectionType::Fade));
    // The old tree, with its stored values, gives the same 1.2 bytes.
    std::vector<std::uint8_t> again;
    ASSERT_FALSE(fmt::serialize(old, &again));
    EXPECT_EQ(again, bytes);
  }
  EXPECT_GT(slots, 10000u);
}
