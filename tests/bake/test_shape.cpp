// The per-node slabs of format 1.1 (svo/bake/shape.h): conservative at every level against the
// triangles, nested (a parent's shape holds its children's), thin on plane-parallel faces,
// deterministic, and absent with Shape::Cube.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "bake_test_util.h"
#include "svo/bake/bake.h"
#include "svo/bake/import.h"
#include "svo/bake/shape.h"
#include "svo/format/format.h"
#include "svo/format/slab.h"

using namespace svo::bake;
using namespace svo::bake::testutil;
using svo::bake::geom::Vec3d;
namespace format = svo::format;

namespace {

constexpr double kTol = 1e-5;  // cell edges

struct Baked {
  format::Tree tree;
  BakeStats stats;
  std::vector<std::uint8_t> bytes;
  format::View view;
};

void bakeScene(const Scene& s, std::uint32_t res, Baked* out, BakeOptions::Shape shape = BakeOptions::Shape::Slab,
               unsigned threads = 0) {
  BakeOptions o;
  o.resolution = res;
  o.metadata = "{}";
  o.shape = shape;
  o.threads = threads;
  const Error e = bake(o, s, &out->tree, &out->stats, nullptr);
  ASSERT_FALSE(e) << e.message;
  ASSERT_FALSE(format::serialize(out->tree, &out->bytes));
  ASSERT_FALSE(format::View::parse(out->bytes.data(), out->bytes.size(), &out->view));
  const format::Error fe = out->view.validateFull();
  ASSERT_FALSE(fe) << fe.message;
}

double project(const Vec3d& p, const Vec3d& centre, double size, const std::array<float, 3>& n) {
  return ((p[0] - centre[0]) * n[0] + (p[1] - centre[1]) * n[1] + (p[2] - centre[2]) * n[2]) / size;
}

bool inSlab(double d, std::uint8_t byte) {
  const format::Slab s = format::decodeSlab(byte);
  if (s.full) return true;
  return d >= static_cast<double>(s.offset) - s.half - kTol && d <= static_cast<double>(s.offset) + s.half + kTol;
}

// For every level and every node, every triangle's part inside the node's cell (the vertices of
// the clipped polygon, and a barycentric grid of sample points that fall in the cell) lies in the
// node's decoded slab. Brute force: each triangle against every cell of its bounding box.
void expectSlabsHoldTheSurface(const Scene& s, const Baked& b, std::uint32_t levelsToCheck) {
  const format::View& v = b.view;
  const format::FileHeader& h = v.header();
  GridSpec g;
  g.resolution = h.resolution;
  g.voxel_size = h.voxel_size;
  for (int a = 0; a < 3; ++a) g.origin[a] = h.grid_origin[a];
  const std::uint32_t finest = v.levelCount() - 1;
  for (std::uint32_t l = finest + 1; l-- > 0 && finest - l < levelsToCheck;) {
    const format::LevelView& lv = v.level(l);
    ASSERT_NE(lv.slabs, nullptr);
    const auto coords = format::levelCoordinates(v, l);
    std::map<std::uint64_t, std::size_t> index;
    for (std::size_t i = 0; i < coords.size(); ++i) index[geom::mortonEncode(coords[i][0], coords[i][1], coords[i][2])] = i;
    const double size = static_cast<double>(1u << (finest - l));
    const long cells = 1L << l;
    std::size_t checked = 0, points = 0;
    for (const auto& part : s.parts) {
      for (const auto& t : part.triangles) {
        const Vec3d a = toGrid(g, part.positions[t[0]]), bb = toGrid(g, part.positions[t[1]]),
                    c = toGrid(g, part.positions[t[2]]);
        const Vec3d u{bb[0] - a[0], bb[1] - a[1], bb[2] - a[2]}, w{c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        const Vec3d cr{u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        if (cr[0] == 0 && cr[1] == 0 && cr[2] == 0) continue;
        long lo[3], hi[3];
        for (int k = 0; k < 3; ++k) {
          lo[k] = std::max(0L, static_cast<long>(std::floor(std::min({a[k], bb[k], c[k]}) / size)) - 1);
          hi[k] = std::min(cells - 1, static_cast<long>(std::floor(std::max({a[k], bb[k], c[k]}) / size)) + 1);
        }
        for (long z = lo[2]; z <= hi[2]; ++z)
          for (long y = lo[1]; y <= hi[1]; ++y)
            for (long x = lo[0]; x <= hi[0]; ++x) {
              const Vec3d centre{(double(x) + 0.5) * size, (double(y) + 0.5) * size, (double(z) + 0.5) * size};
              if (!geom::triangleBoxOverlap(centre, 0.5 * size, a, bb, c)) continue;
              const auto it = index.find(geom::mortonEncode(static_cast<std::uint32_t>(x), static_cast<std::uint32_t>(y),
                                                            static_cast<std::uint32_t>(z)));
              ASSERT_NE(it, index.end()) << "level " << l << ": a triangle overlaps a cell with no node";
              const std::size_t i = it->second;
              const auto n = format::decodeNormalOct16(lv.normal(i));
              const std::uint8_t slab = lv.slabs[i];
              Vec3d poly[9];
              const Vec3d blo{double(x) * size, double(y) * size, double(z) * size};
              const Vec3d bhi{double(x + 1) * size, double(y + 1) * size, double(z + 1) * size};
              const int m = geom::clipTriangleToBox(a, bb, c, blo, bhi, poly);
              for (int k = 0; k < m; ++k) {
                const double d = project(poly[k], centre, size, n);
                ASSERT_TRUE(inSlab(d, slab)) << "level " << l << " node " << i << " clipped vertex d " << d << " slab "
                                             << int(slab);
              }
              constexpr int kSteps = 12;
              for (int p = 0; p <= kSteps; ++p)
                for (int q = 0; p + q <= kSteps; ++q) {
                  const double wb = double(p) / kSteps, wc = double(q) / kSteps, wa = 1 - wb - wc;
                  const Vec3d pt{wa * a[0] + wb * bb[0] + wc * c[0], wa * a[1] + wb * bb[1] + wc * c[1],
                                 wa * a[2] + wb * bb[2] + wc * c[2]};
                  bool inside = true;
                  for (int k = 0; k < 3; ++k) inside = inside && pt[k] >= blo[k] && pt[k] <= bhi[k];
                  if (!inside) continue;
                  ++points;
                  const double d = project(pt, centre, size, n);
                  ASSERT_TRUE(inSlab(d, slab)) << "level " << l << " node " << i << " surface point d " << d << " slab "
                                               << int(slab);
                }
              ++checked;
            }
      }
    }
    EXPECT_GT(checked, 0u) << "level " << l;
    EXPECT_GT(points, 0u) << "level " << l;
  }
}

// Every vertex of every child's cube ∩ slab lies in its parent's slab.
void expectNested(const Baked& b) {
  const format::View& v = b.view;
  const std::uint32_t finest = v.levelCount() - 1;
  std::size_t checked = 0;
  for (std::uint32_t l = 0; l < finest; ++l) {
    const format::LevelView& lv = v.level(l);
    const format::LevelView& cv = v.level(l + 1);
    const auto coords = format::levelCoordinates(v, l);
    const double size = static_cast<double>(1u << (finest - l));
    std::vector<Vec3d> verts;
    for (std::uint64_t i = 0; i < lv.node_count; ++i) {
      const Vec3d centre{(coords[i][0] + 0.5) * size, (coords[i][1] + 0.5) * size, (coords[i][2] + 0.5) * size};
      const auto n = format::decodeNormalOct16(lv.normal(i));
      for (unsigned slot = 0; slot < 8; ++slot) {
        if (!(lv.mask(i) & (1u << slot))) continue;
        const std::uint64_t j = lv.childIndex(i, slot);
        const Vec3d cc{centre[0] + ((slot & 1u) ? 0.25 : -0.25) * size, centre[1] + ((slot & 2u) ? 0.25 : -0.25) * size,
                       centre[2] + ((slot & 4u) ? 0.25 : -0.25) * size};
        verts.clear();
        geom::slabPolytopeVertices(cc, size / 2, format::decodeNormalOct16(cv.normal(j)), cv.slabs[j], &verts);
        ASSERT_FALSE(verts.empty()) << "level " << l + 1 << " node " << j << ": slab misses its cube";
        for (const Vec3d& p : verts) {
          const double d = project(p, centre, size, n);
          ASSERT_TRUE(inSlab(d, lv.slabs[i])) << "level " << l << " node " << i << " slab " << int(lv.slabs[i])
                                              << " does not hold child " << j << " (d " << d << ")";
        }
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 0u);
}

}  // namespace

TEST(ShapeGeometry, ClipTriangleToBox) {
  Vec3d out[9];
  const Vec3d lo{0, 0, 0}, hi{1, 1, 1};
  // Inside: unchanged.
  EXPECT_EQ(geom::clipTriangleToBox({0.1, 0.1, 0.5}, {0.9, 0.1, 0.5}, {0.1, 0.9, 0.5}, lo, hi, out), 3);
  // Outside: nothing.
  EXPECT_EQ(geom::clipTriangleToBox({2, 2, 2}, {3, 2, 2}, {2, 3, 2}, lo, hi, out), 0);
  // A big triangle in the plane z = 0.5 covering the box's section: the square.
  const int m = geom::clipTriangleToBox({-1, -1, 0.5}, {5, -1, 0.5}, {-1, 5, 0.5}, lo, hi, out);
  ASSERT_EQ(m, 4);
  double area = 0;
  for (int i = 0; i < m; ++i) {
    const Vec3d& p = out[i];
    const Vec3d& q = out[(i + 1) % m];
    area += p[0] * q[1] - q[0] * p[1];
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(p[k], 0.0);
      EXPECT_LE(p[k], 1.0);
    }
    EXPECT_DOUBLE_EQ(p[2], 0.5);
  }
  EXPECT_NEAR(std::fabs(area) / 2, 1.0, 1e-12);
  // A slanted triangle crossing a corner: a hexagon-ish polygon, every vertex in the box and on
  // the triangle's plane x + y + z = 1.5.
  const int k = geom::clipTriangleToBox({3, -1, -0.5}, {-1, 3, -0.5}, {-1, -1, 3.5}, lo, hi, out);
  EXPECT_EQ(k, 6);
  for (int i = 0; i < k; ++i) EXPECT_NEAR(out[i][0] + out[i][1] + out[i][2], 1.5, 1e-12);
}

// clipTriangleToBox skips the half-spaces that keep or drop every vertex (a speed-up of the
// shape stage); the polygon must be the plain Sutherland-Hodgman one bit for bit (the slabs and
// so the file bytes depend on it), also where vertices lie exactly on the box's planes.
namespace {
int clipPlain(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& lo, const Vec3d& hi, Vec3d out[9]) {
  Vec3d buf[2][9];
  int n = 3;
  buf[0][0] = a;
  buf[0][1] = b;
  buf[0][2] = c;
  int cur = 0;
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const Vec3d* in = buf[cur];
      Vec3d* o = buf[cur ^ 1];
      int m = 0;
      auto inside = [&](const Vec3d& p) { return side == 0 ? p[axis] - lo[axis] : hi[axis] - p[axis]; };
      for (int i = 0; i < n; ++i) {
        const Vec3d& p = in[i];
        const Vec3d& q = in[(i + 1) % n];
        const double dp = inside(p), dq = inside(q);
        if (dp >= 0) o[m++] = p;
        if ((dp >= 0) != (dq >= 0)) {
          const double t = dp / (dp - dq);
          Vec3d x;
          for (int k = 0; k < 3; ++k) x[k] = p[k] + t * (q[k] - p[k]);
          x[axis] = side == 0 ? lo[axis] : hi[axis];
          o[m++] = x;
        }
      }
      n = m;
      cur ^= 1;
      if (n == 0) return 0;
    }
  }
  for (int i = 0; i < n; ++i) out[i] = buf[cur][i];
  return n;
}
}  // namespace

TEST(ShapeGeometry, ClipTriangleToBoxEqualsThePlainClip) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.5, 2.5);
  std::uniform_int_distribution<int> grid(-2, 10);  // quarter-cell points: on the planes often
  const double e = 1e-9;
  for (int k = 0; k < 300000; ++k) {
    Vec3d v[3];
    for (auto& p : v)
      for (auto& x : p) x = k % 2 ? u(rng) : 0.25 * grid(rng);
    const double cx = k % 3, s = k % 7 == 0 ? 4.0 : 1.0;
    const Vec3d lo{cx * s - e, -e, -e}, hi{(cx + 1) * s + e, s + e, s + e};
    Vec3d a[9], b[9];
    const int m = geom::clipTriangleToBox(v[0], v[1], v[2], lo, hi, a);
    ASSERT_EQ(m, clipPlain(v[0], v[1], v[2], lo, hi, b)) << k;
    for (int i = 0; i < m; ++i) ASSERT_TRUE(std::memcmp(&a[i], &b[i], sizeof(Vec3d)) == 0) << k << " " << i;
  }
}

TEST(ShapeGeometry, SlabPolytopeVertices) {
  std::vector<Vec3d> v;
  geom::slabPolytopeVertices({0, 0, 0}, 2.0, {0, 0, 1}, format::kSlabFull, &v);
  EXPECT_EQ(v.size(), 8u);
  // A thin slab around z = 0 along +z: the square's 4 edge crossings on each of the 2 planes.
  v.clear();
  const std::uint8_t b = format::encodeSlab(-0.01, 0.01);
  ASSERT_NE(b, format::kSlabFull);
  geom::slabPolytopeVertices({0, 0, 0}, 2.0, {0, 0, 1}, b, &v);
  EXPECT_EQ(v.size(), 8u);
  const format::Slab s = format::decodeSlab(b);
  for (const Vec3d& p : v) {
    EXPECT_NEAR(std::fabs(p[0]), 1.0, 1e-12);
    EXPECT_NEAR(std::fabs(p[1]), 1.0, 1e-12);
    EXPECT_TRUE(std::fabs(p[2] / 2.0 - s.offset - s.half) < 1e-6 || std::fabs(p[2] / 2.0 - s.offset + s.half) < 1e-6);
  }
}

TEST(Shape, AnalyticMeshesSlabsHoldTheSurfaceAndNest) {
  Scene s = sphereScene(1.0, 16, 32, {0.1, -0.2, 0.3});
  Scene box = boxScene({-0.6f, -0.45f, -0.3f}, {0.35f, 0.5f, 0.2f});
  s.parts.push_back(box.parts[0]);
  updateBounds(&s);
  Baked b;
  bakeScene(s, 32, &b);
  ASSERT_EQ(b.view.header().version_minor, 2);
  ASSERT_NE(b.view.level(0).slabs, nullptr);
  expectSlabsHoldTheSurface(s, b, 99);
  expectNested(b);
  // Counts in the stats match the bytes.
  for (std::uint32_t l = 0; l < b.view.levelCount(); ++l) {
    std::uint64_t full = 0, total = 0;
    for (std::uint64_t i = 0; i < b.view.level(l).node_count; ++i) full += b.view.level(l).slabs[i] == format::kSlabFull;
    for (auto c : b.stats.levels[l].shape_half_codes) total += c;
    EXPECT_EQ(b.stats.levels[l].shape_full, full) << l;
    EXPECT_EQ(total, b.view.level(l).node_count) << l;
  }
}

TEST(Shape, AssimpMeshSlabsHoldTheSurfaceAndNest) {
  Scene s;
  const std::string path = SVO_ASSIMP_MODELS_DIR "/OBJ/spider.obj";
  const Error e = importScene(path, &s, nullptr);
  ASSERT_FALSE(e) << e.message;
  Baked b;
  bakeScene(s, 64, &b);
  expectSlabsHoldTheSurface(s, b, 99);
  expectNested(b);
}

// A box whose faces are parallel to the grid planes (at offsets inside the cells): the face
// voxels' slabs are planes, h <= 1/32 wherever one face alone crosses the voxel.
TEST(Shape, PlaneParallelBoxGivesThinSlabs) {
  const Scene s = boxScene({-0.6f, -0.43f, -0.31f}, {0.6f, 0.47f, 0.29f});
  Baked b;
  bakeScene(s, 64, &b);
  const format::LevelView& leaves = b.view.level(b.view.levelCount() - 1);
  std::uint64_t thin = 0, full = 0;
  for (std::uint64_t i = 0; i < leaves.node_count; ++i) {
    const std::uint8_t code = leaves.slabs[i];
    if (code != format::kSlabFull && format::decodeSlab(code).half <= 1.0f / 32) ++thin;
    if (code == format::kSlabFull) ++full;
  }
  const double fraction = static_cast<double>(thin) / static_cast<double>(leaves.node_count);
  std::printf("plane-parallel box at 64^3: %llu of %llu leaves (%.1f%%) with h <= 1/32, %llu whole cubes\n",
              static_cast<unsigned long long>(thin), static_cast<unsigned long long>(leaves.node_count), 100 * fraction,
              static_cast<unsigned long long>(full));
  EXPECT_GT(fraction, 0.9);
}

TEST(Shape, DeterministicAcrossThreadCounts) {
  Scene s;
  ASSERT_FALSE(importScene(SVO_ASSIMP_MODELS_DIR "/OBJ/spider.obj", &s, nullptr));
  Baked a, b;
  bakeScene(s, 128, &a, BakeOptions::Shape::Slab, 1);
  bakeScene(s, 128, &b, BakeOptions::Shape::Slab, 2);
  EXPECT_EQ(a.bytes, b.bytes);
  EXPECT_NE(a.view.level(a.view.levelCount() - 1).slabs, nullptr);
}

// Shape::Cube gives a file without Shape sections: the slab bake's tree without its slabs, byte
// for byte (both version 1.2).
TEST(Shape, CubeIsTheSlabBakeWithoutShapes) {
  const Scene s = sphereScene(1.0, 12, 24);
  Baked slab, cube;
  bakeScene(s, 32, &slab);
  bakeScene(s, 32, &cube, BakeOptions::Shape::Cube);
  EXPECT_EQ(cube.view.header().version_minor, 2);
  EXPECT_EQ(slab.view.header().version_minor, 2);
  for (std::uint32_t l = 0; l < cube.view.levelCount(); ++l) EXPECT_EQ(cube.view.level(l).slabs, nullptr);
  for (const auto& lc : cube.stats.levels) EXPECT_EQ(lc.shape_full, 0u);
  format::Tree stripped = slab.tree;
  for (auto& d : stripped.levels) d.slabs.clear();
  std::vector<std::uint8_t> bytes;
  ASSERT_FALSE(format::serialize(stripped, &bytes));
  EXPECT_EQ(bytes, cube.bytes);
}
