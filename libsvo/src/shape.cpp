// The per-node slabs of format 1.1. The contract is in svo/bake/shape.h.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include <tbb/parallel_for.h>

#include "svo/bake/shape.h"
#include "svo/format/slab.h"

namespace svo::bake {

using geom::Vec3d;

int geom::clipTriangleToBox(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& lo, const Vec3d& hi,
                            Vec3d out[9]) {
  // Each of the 6 half-spaces adds at most one vertex to a convex polygon: 3 + 6 = 9.
  // Sutherland-Hodgman, with two shortcuts that give the very same polygon: a half-space that
  // holds every vertex leaves the polygon as it is (same points, same order: no copy), and one
  // that holds none empties it (return at once). Most (triangle, cell) pairs of a bake are one
  // or the other for most of the six planes.
  Vec3d buf[2][9];
  int n = 3;
  buf[0][0] = a;
  buf[0][1] = b;
  buf[0][2] = c;
  int cur = 0;
  double d[9];
  for (int axis = 0; axis < 3; ++axis) {
    for (int side = 0; side < 2; ++side) {
      const Vec3d* in = buf[cur];
      // Signed distance inside the half-space: >= 0 keeps the point.
      int inside = 0;
      if (side == 0) {
        for (int i = 0; i < n; ++i) inside += (d[i] = in[i][axis] - lo[axis]) >= 0;
      } else {
        for (int i = 0; i < n; ++i) inside += (d[i] = hi[axis] - in[i][axis]) >= 0;
      }
      if (inside == 0) return 0;
      if (inside == n) continue;
      Vec3d* o = buf[cur ^ 1];
      int m = 0;
      for (int i = 0; i < n; ++i) {
        const int j = i + 1 == n ? 0 : i + 1;
        const Vec3d& p = in[i];
        const Vec3d& q = in[j];
        const double dp = d[i], dq = d[j];
        if (dp >= 0) o[m++] = p;
        if ((dp >= 0) != (dq >= 0)) {
          const double t = dp / (dp - dq);
          Vec3d x;
          for (int k = 0; k < 3; ++k) x[k] = p[k] + t * (q[k] - p[k]);
          x[axis] = side == 0 ? lo[axis] : hi[axis];  // exactly on the plane
          o[m++] = x;
        }
      }
      n = m;
      cur ^= 1;
    }
  }
  for (int i = 0; i < n; ++i) out[i] = buf[cur][i];
  return n;
}

namespace {

// slabPolytopeVertices, each vertex handed to f instead of stored (the parents' pass projects
// them at once). The corners' distances are computed once each (the same doubles the edges
// would recompute).
template <typename F>
void forEachSlabPolytopeVertex(const Vec3d& centre, double size, const std::array<float, 3>& nf, std::uint8_t slab,
                               F&& f) {
  const format::Slab s = format::decodeSlab(slab);
  const Vec3d n{nf[0], nf[1], nf[2]};
  const double half = 0.5 * size;
  Vec3d corner[8];
  for (unsigned k = 0; k < 8; ++k) {
    corner[k] = Vec3d{centre[0] + ((k & 1u) ? half : -half), centre[1] + ((k & 2u) ? half : -half),
                      centre[2] + ((k & 4u) ? half : -half)};
  }
  if (s.full) {
    for (unsigned k = 0; k < 8; ++k) f(corner[k]);
    return;
  }
  double dist[8];
  for (unsigned k = 0; k < 8; ++k) {
    const Vec3d& p = corner[k];
    dist[k] = ((p[0] - centre[0]) * n[0] + (p[1] - centre[1]) * n[1] + (p[2] - centre[2]) * n[2]) / size;
  }
  const double lo = static_cast<double>(s.offset) - s.half, hi = static_cast<double>(s.offset) + s.half;
  for (unsigned k = 0; k < 8; ++k) {
    if (dist[k] >= lo && dist[k] <= hi) f(corner[k]);
  }
  // The 12 edges: corner k to corner k | bit, for corners with that bit clear.
  for (unsigned k = 0; k < 8; ++k) {
    for (unsigned bit = 1; bit < 8; bit <<= 1) {
      if (k & bit) continue;
      const Vec3d& p = corner[k];
      const Vec3d& q = corner[k | bit];
      const double dp = dist[k], dq = dist[k | bit];
      for (double plane : {lo, hi}) {
        if ((dp - plane) * (dq - plane) >= 0 || dp == dq) continue;  // corners counted above
        const double t = (plane - dp) / (dq - dp);
        f(Vec3d{p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), p[2] + t * (q[2] - p[2])});
      }
    }
  }
}

}  // namespace

void geom::slabPolytopeVertices(const Vec3d& centre, double size, const std::array<float, 3>& nf, std::uint8_t slab,
                                std::vector<Vec3d>* out) {
  forEachSlabPolytopeVertex(centre, size, nf, slab, [&](const Vec3d& v) { out->push_back(v); });
}

namespace {

// Float bits ordered like the floats (for the atomic min/max of non-NaN values).
inline float roundDown(double d) {
  float f = static_cast<float>(d);
  if (static_cast<double>(f) > d) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}
inline float roundUp(double d) {
  float f = static_cast<float>(d);
  if (static_cast<double>(f) < d) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}
inline void atomicMin(std::atomic<float>& a, float v) {
  float cur = a.load(std::memory_order_relaxed);
  while (v < cur && !a.compare_exchange_weak(cur, v, std::memory_order_relaxed)) {
  }
}
inline void atomicMax(std::atomic<float>& a, float v) {
  float cur = a.load(std::memory_order_relaxed);
  while (v > cur && !a.compare_exchange_weak(cur, v, std::memory_order_relaxed)) {
  }
}

// Morton code (0..63) of the cell (x, y, z) of a 4^3 block, indexed by x | y << 2 | z << 4.
constexpr auto kBlockMorton = [] {
  std::array<std::uint8_t, 64> t{};
  for (unsigned i = 0; i < 64; ++i) {
    const unsigned x = i & 3u, y = (i >> 2) & 3u, z = i >> 4;
    t[i] = static_cast<std::uint8_t>((x & 1u) | ((y & 1u) << 1) | ((z & 1u) << 2) | ((x & 2u) << 2) | ((y & 2u) << 3) |
                                     ((z & 2u) << 4));
  }
  return t;
}();

// Where a code would go in a level's sorted codes, without a binary search over the whole level
// (its last steps miss the cache once per lookup): the codes are bucketed by their top bits, one
// bucket per 4 codes or so (1 byte per code), and only the code's bucket is searched.
class CodeIndex {
 public:
  CodeIndex(const std::vector<std::uint64_t>& codes, std::uint32_t codeBits) {
    std::uint32_t bucketBits = 0;
    if (codes.size() < std::numeric_limits<std::uint32_t>::max()) {
      while (bucketBits < codeBits && (std::uint64_t{4} << bucketBits) <= codes.size()) ++bucketBits;
    }
    shift_ = codeBits - bucketBits;
    const std::size_t buckets = std::size_t{1} << bucketBits;
    start_.resize(buckets + 1);
    std::size_t i = 0;
    for (std::size_t b = 0; b < buckets; ++b) {
      while (i < codes.size() && (codes[i] >> shift_) < b) ++i;
      start_[b] = static_cast<std::uint32_t>(i);
    }
    start_[buckets] = static_cast<std::uint32_t>(std::min<std::size_t>(codes.size(), std::numeric_limits<std::uint32_t>::max()));
    whole_ = bucketBits == 0;
  }
  // The first position whose code is >= code (codes.size() when none); code < 2^codeBits.
  std::size_t lowerBound(const std::vector<std::uint64_t>& codes, std::uint64_t code) const {
    if (whole_) return static_cast<std::size_t>(std::lower_bound(codes.begin(), codes.end(), code) - codes.begin());
    const std::size_t b = static_cast<std::size_t>(code >> shift_);
    const auto begin = codes.begin() + static_cast<std::ptrdiff_t>(start_[b]);
    const auto end = codes.begin() + static_cast<std::ptrdiff_t>(start_[b + 1]);
    return static_cast<std::size_t>(std::lower_bound(begin, end, code) - codes.begin());
  }

 private:
  std::uint32_t shift_ = 0;
  bool whole_ = true;
  std::vector<std::uint32_t> start_;
};

// The triangles in grid space (the voxelizer's frame: g = (p - origin) / h), degenerate ones
// dropped (they turn no voxel on either). voxelize() has validated the scene.
struct Triangles {
  std::vector<Vec3d> a, b, c;
};
Triangles gridTriangles(const Scene& scene, const GridSpec& grid) {
  Triangles t;
  std::size_t total = 0;
  for (const MeshPart& part : scene.parts) total += part.triangles.size();
  t.a.reserve(total);
  t.b.reserve(total);
  t.c.reserve(total);
  const double h = grid.voxel_size;
  for (const MeshPart& part : scene.parts) {
    const std::size_t nv = part.positions.size();
    auto g = [&](std::uint32_t i) {
      const auto& p = part.positions[i];
      return Vec3d{(static_cast<double>(p[0]) - grid.origin[0]) / h, (static_cast<double>(p[1]) - grid.origin[1]) / h,
                   (static_cast<double>(p[2]) - grid.origin[2]) / h};
    };
    for (const auto& tri : part.triangles) {
      if (tri[0] >= nv || tri[1] >= nv || tri[2] >= nv) continue;
      const Vec3d a = g(tri[0]), b = g(tri[1]), c = g(tri[2]);
      const double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
      const double vx = c[0] - a[0], vy = c[1] - a[1], vz = c[2] - a[2];
      const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
      if (!(cx * cx + cy * cy + cz * cz > 0)) continue;
      t.a.push_back(a);
      t.b.push_back(b);
      t.c.push_back(c);
    }
  }
  return t;
}

// Levels fromLevel-1 .. 0 from the children's shapes: the vertices of each child's cube ∩ slab,
// projected on the parent's decoded normal. Children of a node are contiguous on the next level
// (Morton order), found in one merge pass; then the nodes of a level are independent (computed in
// parallel, each by the same operations whatever thread runs it). `finest` is the leaf level (for the node sizes).
Error parentShapes(const LevelCodes& codes, format::Tree* tree, std::uint32_t fromLevel, ShapeStats* statsOut,
                   Progress* progress) {
  ShapeStats& stats = *statsOut;
  const std::uint32_t finest = static_cast<std::uint32_t>(tree->levels.size() - 1);
  std::vector<std::uint64_t> firstChild;
  for (std::uint32_t l = fromLevel; l-- > 0;) {
    if (progress && !progress->poll(0.9f + 0.1f * static_cast<float>(fromLevel - l) / static_cast<float>(fromLevel))) {
      for (auto& d : tree->levels) d.slabs.clear();
      return Error::make(ErrorCode::Cancelled, "shape computation cancelled");
    }
    const std::vector<std::uint64_t>& lc = codes[l];
    const std::vector<std::uint64_t>& cc = codes[l + 1];
    format::LevelData& ld = tree->levels[l];
    const format::LevelData& cd = tree->levels[l + 1];
    const double size = static_cast<double>(std::uint64_t{1} << (finest - l));
    ld.slabs.resize(lc.size());
    firstChild.resize(lc.size() + 1);
    std::size_t next = 0;
    for (std::size_t i = 0; i < lc.size(); ++i) {
      firstChild[i] = next;
      while (next < cc.size() && (cc[next] >> 3) == lc[i]) ++next;
    }
    firstChild[lc.size()] = next;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, lc.size(), 1024), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        std::uint32_t x, y, z;
        geom::mortonDecode(lc[i], &x, &y, &z);
        const Vec3d centre{(x + 0.5) * size, (y + 0.5) * size, (z + 0.5) * size};
        const auto n = format::decodeNormalOct16(ld.normals[i]);
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for (std::uint64_t j = firstChild[i]; j < firstChild[i + 1]; ++j) {
          std::uint32_t cx, cy, cz;
          geom::mortonDecode(cc[j], &cx, &cy, &cz);
          const Vec3d childCentre{(cx + 0.5) * size / 2, (cy + 0.5) * size / 2, (cz + 0.5) * size / 2};
          forEachSlabPolytopeVertex(childCentre, size / 2, format::decodeNormalOct16(cd.normals[j]), cd.slabs[j],
                                    [&](const Vec3d& v) {
            const double d = ((v[0] - centre[0]) * n[0] + (v[1] - centre[1]) * n[1] + (v[2] - centre[2]) * n[2]) / size;
            lo = std::min(lo, d);
            hi = std::max(hi, d);
          });
        }
        ld.slabs[i] = lo <= hi ? format::encodeSlab(roundDown(lo), roundUp(hi)) : format::kSlabFull;
      }
    });
    for (const std::uint8_t s : ld.slabs) {
      if (s == format::kSlabFull) ++stats.full[l];
      ++stats.half_codes[l][s & 7u];
    }
  }
  return Error::ok();
}

}  // namespace

Error computeShapes(const Scene& scene, const GridSpec& grid, const LevelCodes& codes, format::Tree* tree,
                    ShapeStats* statsOut, Progress* progress, const std::uint32_t* regionLo,
                    const std::uint32_t* regionHi) {
  const std::size_t levelCount = tree->levels.size();
  if (codes.size() != levelCount || levelCount == 0 || grid.resolution != (1u << (levelCount - 1))) {
    return Error::make(ErrorCode::InvalidArgument, "level codes or grid do not match the tree");
  }
  for (std::size_t l = 0; l < levelCount; ++l) {
    if (codes[l].size() != tree->levels[l].nodeCount()) {
      return Error::make(ErrorCode::InvalidArgument, "level codes do not match the tree at level " + std::to_string(l));
    }
  }
  if (progress) progress->start("shape");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};

  const Triangles tris = gridTriangles(scene, grid);
  ShapeStats stats;
  stats.full.assign(levelCount, 0);
  stats.half_codes.assign(levelCount, {});
  const std::uint32_t finest = static_cast<std::uint32_t>(levelCount - 1);
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> pairs{0};
  // The finest level from the triangles.
  {
    const std::uint32_t l = finest;
    const std::vector<std::uint64_t>& lc = codes[l];
    format::LevelData& ld = tree->levels[l];
    const std::size_t count = lc.size();
    std::vector<std::array<float, 3>> normals(count);
    for (std::size_t i = 0; i < count; ++i) normals[i] = format::decodeNormalOct16(ld.normals[i]);
    std::vector<std::atomic<float>> dmin(count), dmax(count);
    for (std::size_t i = 0; i < count; ++i) {
      dmin[i].store(std::numeric_limits<float>::infinity(), std::memory_order_relaxed);
      dmax[i].store(-std::numeric_limits<float>::infinity(), std::memory_order_relaxed);
    }
    const double size = static_cast<double>(std::uint64_t{1} << (finest - l));  // grid units
    const std::int64_t cells = std::int64_t{1} << l;
    const CodeIndex index(lc, 3 * l);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, tris.a.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
      if (stop.load(std::memory_order_relaxed)) return;
      if (progress && !progress->poll(0.9f * static_cast<float>(r.begin()) / static_cast<float>(tris.a.size()))) {
        stop = true;
        return;
      }
      std::uint64_t myPairs = 0;
      for (std::size_t ti = r.begin(); ti < r.end(); ++ti) {
        const Vec3d& a = tris.a[ti];
        const Vec3d& b = tris.b[ti];
        const Vec3d& c = tris.c[ti];
        std::int64_t lo[3], hi[3];
        if (!geom::triangleCellRange(a, b, c, size, cells, lo, hi)) continue;
        // Which path walks the cells is decided on the whole range (so a region's cells get the
        // very tests a whole-grid run gives them); then the range is clipped to the region.
        const std::int64_t volume = (hi[0] - lo[0] + 1) * (hi[1] - lo[1] + 1) * (hi[2] - lo[2] + 1);
        if (regionLo) {
          bool empty = false;
          for (int k = 0; k < 3; ++k) {
            lo[k] = std::max<std::int64_t>(lo[k], regionLo[k]);
            hi[k] = std::min<std::int64_t>(hi[k], regionHi[k]);
            empty = empty || lo[k] > hi[k];
          }
          if (empty) continue;
        }
        // Leaf i, cell (ix, iy, iz): clip and project (a pair when the polygon is not empty).
        auto visit = [&](std::int64_t ix, std::int64_t iy, std::int64_t iz, std::size_t i) {
          const double x = static_cast<double>(ix), y = static_cast<double>(iy), z = static_cast<double>(iz);
          const Vec3d blo{x * size - kOverlapEpsilon, y * size - kOverlapEpsilon, z * size - kOverlapEpsilon};
          const Vec3d bhi{(x + 1) * size + kOverlapEpsilon, (y + 1) * size + kOverlapEpsilon,
                          (z + 1) * size + kOverlapEpsilon};
          Vec3d poly[9];
          const int m = geom::clipTriangleToBox(a, b, c, blo, bhi, poly);
          if (m == 0) return;
          const Vec3d centre{(x + 0.5) * size, (y + 0.5) * size, (z + 0.5) * size};
          const auto& n = normals[i];
          double dlo = std::numeric_limits<double>::infinity(), dhi = -dlo;
          for (int k = 0; k < m; ++k) {
            const double d = ((poly[k][0] - centre[0]) * n[0] + (poly[k][1] - centre[1]) * n[1] +
                              (poly[k][2] - centre[2]) * n[2]) / size;
            dlo = std::min(dlo, d);
            dhi = std::max(dhi, d);
          }
          atomicMin(dmin[i], roundDown(dlo));
          atomicMax(dmax[i], roundUp(dhi));
          ++myPairs;
        };
        // The range by aligned 4^3 blocks: a block's 64 cells have the consecutive Morton codes
        // [block << 6, block << 6 + 64), so one search gives the block's on leaves as a bit mask
        // and their indices. A pair needs an on leaf, so the cells that are off (and blocks with
        // none on) are skipped before any geometric test: the same pairs as testing every cell.
        // Small triangles clip every on cell of their range; large ones (more than 64 cells)
        // first skip the blocks, then the cells, that the exact overlap test rejects.
        const bool large = volume > 64;
        for (std::int64_t bz = lo[2] >> 2; bz <= hi[2] >> 2; ++bz)
          for (std::int64_t by = lo[1] >> 2; by <= hi[1] >> 2; ++by)
            for (std::int64_t bx = lo[0] >> 2; bx <= hi[0] >> 2; ++bx) {
              const std::uint64_t base = geom::mortonEncode(static_cast<std::uint32_t>(bx), static_cast<std::uint32_t>(by),
                                                            static_cast<std::uint32_t>(bz)) << 6;
              const std::size_t start = index.lowerBound(lc, base);
              std::uint64_t mask = 0;
              for (std::size_t k = start; k < count && lc[k] < base + 64; ++k) mask |= std::uint64_t{1} << (lc[k] - base);
              if (mask == 0) continue;
              if (large) {
                const Vec3d bc{(4.0 * static_cast<double>(bx) + 2.0) * size, (4.0 * static_cast<double>(by) + 2.0) * size,
                               (4.0 * static_cast<double>(bz) + 2.0) * size};
                if (!geom::triangleBoxOverlap(bc, 2.0 * size + kOverlapEpsilon, a, b, c)) continue;
              }
              for (std::int64_t z = std::max(lo[2], bz * 4); z <= std::min(hi[2], bz * 4 + 3); ++z)
                for (std::int64_t y = std::max(lo[1], by * 4); y <= std::min(hi[1], by * 4 + 3); ++y)
                  for (std::int64_t x = std::max(lo[0], bx * 4); x <= std::min(hi[0], bx * 4 + 3); ++x) {
                    const unsigned bit = kBlockMorton[(x & 3) | ((y & 3) << 2) | ((z & 3) << 4)];
                    if (!((mask >> bit) & 1u)) continue;
                    if (large) {
                      const Vec3d cc{(static_cast<double>(x) + 0.5) * size, (static_cast<double>(y) + 0.5) * size,
                                     (static_cast<double>(z) + 0.5) * size};
                      if (!geom::triangleBoxOverlap(cc, 0.5 * size + kOverlapEpsilon, a, b, c)) continue;
                    }
                    const std::uint64_t below = mask & ((std::uint64_t{1} << bit) - 1);
                    visit(x, y, z, start + static_cast<std::size_t>(__builtin_popcountll(below)));
                  }
            }
      }
      pairs += myPairs;
    });
    if (stop || (progress && progress->cancelled())) {
      for (auto& d : tree->levels) d.slabs.clear();
      return Error::make(ErrorCode::Cancelled, "shape computation cancelled");
    }
    ld.slabs.resize(count);
    for (std::size_t i = 0; i < count; ++i) {
      const float lo = dmin[i].load(std::memory_order_relaxed), hi = dmax[i].load(std::memory_order_relaxed);
      const std::uint8_t s = lo <= hi ? format::encodeSlab(lo, hi) : format::kSlabFull;
      ld.slabs[i] = s;
      if (s == format::kSlabFull) ++stats.full[l];
      ++stats.half_codes[l][s & 7u];
    }
  }
  stats.pairs = pairs;
  if (Error e = parentShapes(codes, tree, finest, &stats, progress)) return e;
  if (statsOut) *statsOut = stats;
  return Error::ok();
}

Error computeParentShapes(const LevelCodes& codes, format::Tree* tree, std::uint32_t fromLevel, ShapeStats* stats,
                          Progress* progress) {
  const std::size_t levelCount = tree->levels.size();
  if (codes.size() != levelCount || fromLevel >= levelCount || !stats || stats->full.size() != levelCount ||
      stats->half_codes.size() != levelCount) {
    return Error::make(ErrorCode::InvalidArgument, "level codes, stats or level do not match the tree");
  }
  for (std::size_t l = 0; l <= fromLevel; ++l) {
    if (codes[l].size() != tree->levels[l].nodeCount()) {
      return Error::make(ErrorCode::InvalidArgument, "level codes do not match the tree at level " + std::to_string(l));
    }
  }
  if (tree->levels[fromLevel].slabs.size() != codes[fromLevel].size()) {
    return Error::make(ErrorCode::InvalidArgument, "level " + std::to_string(fromLevel) + " has no slabs");
  }
  if (progress) progress->start("shape");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};
  return parentShapes(codes, tree, fromLevel, stats, progress);
}

}  // namespace svo::bake
