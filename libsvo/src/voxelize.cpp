// Surface voxelization through OpenVDB meshToVolume plus exact confirmation; attribute
// transfer. The contract is in svo/bake/voxelize.h.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <limits>
#include <memory>
#include <string>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include "svo/bake/voxelize.h"

namespace svo::bake {

using geom::Vec3d;

namespace {

// Returns memory freed by OpenVDB's per-thread temporaries to the system, so that it does not
// add to the peak of the stages after it (glibc keeps freed per-thread arenas resident).
void releaseFreedMemory() {
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
}

bool isPowerOfTwo(std::uint64_t v) { return v != 0 && (v & (v - 1)) == 0; }

// ---- Grid --------------------------------------------------------------------------------------
bool gridCovers(const std::array<float, 3>& bmin, const std::array<float, 3>& bmax,
                const std::array<float, 3>& origin, float h, std::uint32_t res) {
  for (int a = 0; a < 3; ++a) {
    const double lo = (static_cast<double>(bmin[a]) - origin[a]) / h;
    const double hi = (static_cast<double>(bmax[a]) - origin[a]) / h;
    if (!(lo >= 0.0) || !(hi <= static_cast<double>(res))) return false;
  }
  return true;
}

}  // namespace

Error makeGrid(const std::array<float, 3>& bmin, const std::array<float, 3>& bmax,
               std::uint32_t resolution, double voxel_size, GridSpec* out) {
  double extent = 0;
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(bmin[a]) || !std::isfinite(bmax[a]) || bmax[a] < bmin[a]) {
      return Error::make(ErrorCode::InvalidInput, "scene bounds are not finite or inverted");
    }
    extent = std::max(extent, static_cast<double>(bmax[a]) - bmin[a]);
  }
  if (!(extent > 0) || !std::isfinite(extent)) {
    return Error::make(ErrorCode::InvalidInput,
                       "scene has zero extent (all triangles collapse to one point)");
  }
  std::uint32_t res = resolution;
  double h = 0;
  if (voxel_size > 0) {
    if (!std::isfinite(voxel_size)) {
      return Error::make(ErrorCode::InvalidArgument, "voxel size is not finite");
    }
    const double cells = std::ceil(extent / voxel_size);
    if (!(cells <= kMaxResolution)) {
      return Error::make(ErrorCode::InvalidArgument,
                         "voxel size " + std::to_string(voxel_size) + " needs more than " +
                             std::to_string(kMaxResolution) + " cells along the longest extent " +
                             std::to_string(extent));
    }
    res = 1;
    while (res < cells) res <<= 1;
    h = voxel_size;
  } else {
    if (!isPowerOfTwo(resolution) || resolution > kMaxResolution) {
      return Error::make(ErrorCode::InvalidArgument,
                         "resolution " + std::to_string(resolution) +
                             " is not a power of two in [1, 65536]");
    }
    h = extent / resolution;
  }
  GridSpec g;
  g.resolution = res;
  for (int a = 0; a < 3; ++a) {
    const double centre = 0.5 * (static_cast<double>(bmin[a]) + bmax[a]);
    g.origin[a] = static_cast<float>(centre - 0.5 * res * h);
  }
  g.voxel_size = static_cast<float>(h);
  if (!(g.voxel_size > 0) || !std::isfinite(g.voxel_size)) {
    return Error::make(ErrorCode::InvalidInput, "voxel size underflows or overflows a float");
  }
  // Float rounding of the origin and h may leave a bounds corner a hair outside: grow h (the
  // grid grows upward from the origin) and, should the minimum side fail, lower the origin.
  for (int iter = 0; iter < 4096 && !gridCovers(bmin, bmax, g.origin, g.voxel_size, res); ++iter) {
    for (int a = 0; a < 3; ++a) {
      if (static_cast<double>(bmin[a]) < g.origin[a]) {
        g.origin[a] = std::nextafter(g.origin[a], -std::numeric_limits<float>::infinity());
      }
    }
    g.voxel_size = std::nextafter(g.voxel_size, std::numeric_limits<float>::infinity());
  }
  if (!gridCovers(bmin, bmax, g.origin, g.voxel_size, res)) {
    return Error::make(ErrorCode::InvalidInput,
                       "scene bounds cannot be covered by a float grid (coordinates too large "
                       "for the extent)");
  }
  *out = g;
  return Error::ok();
}

double sceneSurfaceArea(const Scene& scene) {
  double area = 0;
  for (const MeshPart& part : scene.parts) {
    const std::size_t nv = part.positions.size();
    for (const auto& t : part.triangles) {
      if (t[0] >= nv || t[1] >= nv || t[2] >= nv) continue;
      const auto& a = part.positions[t[0]];
      const auto& b = part.positions[t[1]];
      const auto& c = part.positions[t[2]];
      const double ux = double(b[0]) - a[0], uy = double(b[1]) - a[1], uz = double(b[2]) - a[2];
      const double vx = double(c[0]) - a[0], vy = double(c[1]) - a[1], vz = double(c[2]) - a[2];
      const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
      const double ar = 0.5 * std::sqrt(cx * cx + cy * cy + cz * cz);
      if (std::isfinite(ar)) area += ar;
    }
  }
  return area;
}

std::uint64_t estimateLeafVoxels(const Scene& scene, const GridSpec& grid) {
  const double h = grid.voxel_size;
  std::uint64_t tris = 0;
  for (const MeshPart& p : scene.parts) tris += p.triangles.size();
  double est = 1.5 * sceneSurfaceArea(scene) / (h * h);
  est = std::max(est, static_cast<double>(tris));
  const double cap = std::pow(static_cast<double>(grid.resolution), 3.0);
  est = std::min(est, cap);
  return static_cast<std::uint64_t>(std::ceil(est));
}

namespace {

// ---- Triangle soup in grid space ----------------------------------------------------------------
struct Soup {
  std::vector<Vec3d> points;                          // grid space g = (p - origin) / h
  std::vector<std::array<std::uint32_t, 3>> tris;     // into points, non-degenerate only
  std::vector<std::uint32_t> part;                    // per tri: scene part
  std::vector<std::uint32_t> local;                   // per tri: triangle index in the part
  std::vector<std::uint32_t> pointBase;               // per part: first point
};

struct SoupAdapter {
  const Soup* soup;
  std::size_t polygonCount() const { return soup->tris.size(); }
  std::size_t pointCount() const { return soup->points.size(); }
  std::size_t vertexCount(std::size_t) const { return 3; }
  // OpenVDB voxel (i,j,k) is centred on index (i,j,k); our cell i is centred on g = i + 0.5.
  void getIndexSpacePoint(std::size_t n, std::size_t v, openvdb::Vec3d& pos) const {
    const Vec3d& p = soup->points[soup->tris[n][v]];
    pos = openvdb::Vec3d(p[0] - 0.5, p[1] - 0.5, p[2] - 0.5);
  }
};

struct Interrupter {
  Progress* progress = nullptr;
  float lo = 0, hi = 1;
  void start(const char* = nullptr) {}
  void end() {}
  bool wasInterrupted(int percent = -1) {
    if (!progress) return false;
    if (percent < 0) return progress->cancelled();
    return !progress->poll(lo + (hi - lo) * static_cast<float>(percent) / 100.0f);
  }
};

Error buildSoup(const Scene& scene, const GridSpec& grid, Soup* soup, std::uint64_t* degenerate) {
  const double h = grid.voxel_size;
  std::uint64_t total = 0;
  for (const MeshPart& p : scene.parts) total += p.triangles.size();
  if (total >= static_cast<std::uint64_t>(std::numeric_limits<std::int32_t>::max())) {
    return Error::make(ErrorCode::OverBudget, "scene has " + std::to_string(total) +
                                                  " triangles; at most 2^31-2 are supported");
  }
  soup->pointBase.reserve(scene.parts.size());
  *degenerate = 0;
  for (std::size_t pi = 0; pi < scene.parts.size(); ++pi) {
    const MeshPart& part = scene.parts[pi];
    const std::size_t nv = part.positions.size();
    const std::string name = part.name.empty() ? "part " + std::to_string(pi) : part.name;
    if (soup->points.size() + nv >= std::numeric_limits<std::uint32_t>::max()) {
      return Error::make(ErrorCode::OverBudget, "scene has more than 2^32-1 vertices");
    }
    if ((!part.normals.empty() && part.normals.size() != nv) ||
        (!part.colors.empty() && part.colors.size() != nv) ||
        (!part.uvs.empty() && part.uvs.size() != nv)) {
      return Error::make(ErrorCode::InvalidInput,
                         name + ": attribute count differs from the position count");
    }
    if (part.material >= static_cast<int>(scene.materials.size()) || part.material < -1) {
      return Error::make(ErrorCode::InvalidInput, name + ": material index out of range");
    }
    if (part.material >= 0) {
      const int tex = scene.materials[static_cast<std::size_t>(part.material)].texture;
      if (tex >= static_cast<int>(scene.textures.size()) || tex < -1) {
        return Error::make(ErrorCode::InvalidInput, name + ": texture index out of range");
      }
      if (tex >= 0) {
        const Texture& t = scene.textures[static_cast<std::size_t>(tex)];
        if (t.width <= 0 || t.height <= 0 ||
            t.rgba.size() != static_cast<std::size_t>(t.width) * t.height * 4) {
          return Error::make(ErrorCode::InvalidInput,
                             name + ": texture '" + t.name + "' has inconsistent size");
        }
      }
    }
    const auto base = static_cast<std::uint32_t>(soup->points.size());
    soup->pointBase.push_back(base);
    for (std::size_t v = 0; v < nv; ++v) {
      const auto& p = part.positions[v];
      Vec3d g;
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(p[a])) {
          return Error::make(ErrorCode::InvalidInput,
                             name + ": vertex " + std::to_string(v) + " is not finite");
        }
        g[a] = (static_cast<double>(p[a]) - grid.origin[a]) / h;
      }
      soup->points.push_back(g);
    }
    for (std::size_t t = 0; t < part.triangles.size(); ++t) {
      const auto& tri = part.triangles[t];
      if (tri[0] >= nv || tri[1] >= nv || tri[2] >= nv) {
        return Error::make(ErrorCode::InvalidInput,
                           name + ": triangle " + std::to_string(t) + " has an index out of range");
      }
      const Vec3d& a = soup->points[base + tri[0]];
      const Vec3d& b = soup->points[base + tri[1]];
      const Vec3d& c = soup->points[base + tri[2]];
      const double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
      const double vx = c[0] - a[0], vy = c[1] - a[1], vz = c[2] - a[2];
      const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
      if (!(cx * cx + cy * cy + cz * cz > 0)) {
        ++*degenerate;
        continue;
      }
      soup->tris.push_back({base + tri[0], base + tri[1], base + tri[2]});
      soup->part.push_back(static_cast<std::uint32_t>(pi));
      soup->local.push_back(static_cast<std::uint32_t>(t));
    }
  }
  if (soup->tris.empty()) {
    return Error::make(ErrorCode::InvalidInput, "scene has no non-degenerate triangles");
  }
  return Error::ok();
}

// ---- Attribute sampling -------------------------------------------------------------------------
int wrapIndex(int i, int n, int mode) {
  if (mode == 33071) return std::clamp(i, 0, n - 1);  // CLAMP_TO_EDGE
  if (mode == 33648) {                                // MIRRORED_REPEAT
    const int period = 2 * n;
    int m = i % period;
    if (m < 0) m += period;
    return m < n ? m : period - 1 - m;
  }
  int m = i % n;  // REPEAT (and anything unknown)
  return m < 0 ? m + n : m;
}

std::array<float, 3> sampleTexture(const Texture& t, double u, double v) {
  if (!std::isfinite(u) || !std::isfinite(v)) u = v = 0;
  // Keep the coordinates in a range where the integer conversion is exact; repeat and mirror
  // are periodic in 2 (mirror) so reducing by an even number of periods changes nothing; clamp
  // saturates anyway.
  u -= 2.0 * std::floor(u / 2.0);
  v -= 2.0 * std::floor(v / 2.0);
  const double x = u * t.width - 0.5, y = v * t.height - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
  const double ax = x - fx, ay = y - fy;
  const int xs[2] = {wrapIndex(x0, t.width, t.wrap_s), wrapIndex(x0 + 1, t.width, t.wrap_s)};
  const int ys[2] = {wrapIndex(y0, t.height, t.wrap_t), wrapIndex(y0 + 1, t.height, t.wrap_t)};
  std::array<double, 3> acc{0, 0, 0};
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 2; ++i) {
      const double w = (i ? ax : 1 - ax) * (j ? ay : 1 - ay);
      const std::size_t o = (static_cast<std::size_t>(ys[j]) * t.width + xs[i]) * 4;
      for (int c = 0; c < 3; ++c) acc[c] += w * geom::srgbToLinear(t.rgba[o + c]);
    }
  }
  return {static_cast<float>(acc[0]), static_cast<float>(acc[1]), static_cast<float>(acc[2])};
}

void transferAttributes(const Scene& scene, const Soup& soup, std::uint32_t tri,
                        const Vec3d& centre, Leaf* leaf) {
  const auto& t = soup.tris[tri];
  Vec3d bary;
  geom::closestPointOnTriangle(centre, soup.points[t[0]], soup.points[t[1]], soup.points[t[2]],
                               &bary);
  geom::surfaceAttributes(scene, soup.part[tri], soup.local[tri], bary, soup.points[t[0]],
                          soup.points[t[1]], soup.points[t[2]], &leaf->color, &leaf->normal);
}

struct Hit {
  std::uint64_t morton;
  std::uint32_t tri;
};

constexpr double kSqrt3Half = 0.86602540378443864676;
// Float slack on OpenVDB's distances (it stores float world distances).
constexpr double kVdbSlack = 1e-4;

}  // namespace

void geom::surfaceAttributes(const Scene& scene, std::size_t partIndex, std::size_t triangle,
                             const Vec3d& bary, const Vec3d& a, const Vec3d& b, const Vec3d& c,
                             std::array<float, 3>* color, std::array<float, 3>* normal) {
  const MeshPart& part = scene.parts[partIndex];
  const auto& lt = part.triangles[triangle];
  std::array<double, 3> col{1, 1, 1};
  if (part.material >= 0) {
    const Material& m = scene.materials[static_cast<std::size_t>(part.material)];
    for (int k = 0; k < 3; ++k) col[k] = m.base_color[k];
    if (m.texture >= 0 && !part.uvs.empty()) {
      double u = 0, v = 0;
      for (int k = 0; k < 3; ++k) {
        u += bary[k] * part.uvs[lt[k]][0];
        v += bary[k] * part.uvs[lt[k]][1];
      }
      const auto s = sampleTexture(scene.textures[static_cast<std::size_t>(m.texture)], u, v);
      for (int k = 0; k < 3; ++k) col[k] *= s[k];
    }
  }
  if (!part.colors.empty()) {
    for (int ch = 0; ch < 3; ++ch) {
      double vc = 0;
      for (int k = 0; k < 3; ++k) vc += bary[k] * part.colors[lt[k]][ch];
      col[ch] *= vc;
    }
  }
  for (int ch = 0; ch < 3; ++ch) {
    const double v = std::isfinite(col[ch]) ? std::clamp(col[ch], 0.0, 1.0) : 0.0;
    (*color)[ch] = static_cast<float>(v);
  }
  Vec3d n{0, 0, 0};
  if (!part.normals.empty()) {
    for (int k = 0; k < 3; ++k) {
      for (int ch = 0; ch < 3; ++ch) n[ch] += bary[k] * part.normals[lt[k]][ch];
    }
  }
  double len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  if (!(len > 1e-12) || !std::isfinite(len)) {
    const Vec3d u{b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    const Vec3d v{c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    n = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  }
  for (int ch = 0; ch < 3; ++ch) (*normal)[ch] = static_cast<float>(n[ch] / len);
}

Error voxelize(const Scene& scene, const GridSpec& grid, const VoxelizeOptions& options,
               std::vector<Leaf>* out, VoxelizeStats* statsOut) {
  out->clear();
  VoxelizeStats stats;
  Progress* progress = options.progress;
  if (!isPowerOfTwo(grid.resolution) || grid.resolution > kMaxResolution ||
      !(grid.voxel_size > 0) || !std::isfinite(grid.voxel_size)) {
    return Error::make(ErrorCode::InvalidArgument, "invalid grid");
  }
  if (progress) progress->start("voxelize");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } endGuard{progress};

  Soup soup;
  if (Error e = buildSoup(scene, grid, &soup, &stats.degenerate_triangles)) return e;
  const auto res = static_cast<std::int32_t>(std::min<std::uint32_t>(grid.resolution, 1u << 30));
  const double halfCell = 0.5 + kOverlapEpsilon;

  openvdb::initialize();
  using IndexGrid = openvdb::Int32Grid;
  std::vector<Hit> hits;
  try {
    const double h = grid.voxel_size;
    auto transform = openvdb::math::Transform::createLinearTransform(h);
    transform->postTranslate(openvdb::Vec3d(grid.origin[0] + 0.5 * h, grid.origin[1] + 0.5 * h,
                                            grid.origin[2] + 0.5 * h));
    IndexGrid::Ptr indexGrid = IndexGrid::create(static_cast<std::int32_t>(openvdb::util::INVALID_IDX));
    Interrupter interrupter{progress, 0.0f, 0.7f};
    SoupAdapter adapter{&soup};
    const auto tMtv = std::chrono::steady_clock::now();
    openvdb::FloatGrid::Ptr dist = openvdb::tools::meshToVolume<openvdb::FloatGrid>(
        interrupter, adapter, *transform, 1.0f, 1.0f, openvdb::tools::UNSIGNED_DISTANCE_FIELD,
        indexGrid.get());
    if (progress && progress->cancelled()) {
      return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
    }
    const auto tConfirm = std::chrono::steady_clock::now();
    stats.seconds_mesh_to_volume = std::chrono::duration<double>(tConfirm - tMtv).count();
    releaseFreedMemory();
    stats.vdb_active_voxels = dist->activeVoxelCount();
    stats.vdb_bytes = dist->memUsage() + indexGrid->memUsage();

    using LeafT = openvdb::FloatTree::LeafNodeType;
    std::vector<const LeafT*> leaves;
    leaves.reserve(dist->tree().leafCount());
    dist->tree().getNodes(leaves);

    // Pass 1: candidates, fast confirmation by the closest triangle.
    struct Pending {
      openvdb::Coord ijk;
      std::uint32_t tri;
    };
    // Per-thread output; the order of the pieces does not matter because every voxel appears
    // once and the hits are sorted by Morton code afterwards.
    tbb::enumerable_thread_specific<std::vector<Hit>> localHits;
    tbb::enumerable_thread_specific<std::vector<Pending>> localPending;
    std::atomic<std::uint64_t> candidates{0}, fast{0};
    std::atomic<bool> stop{false};
    const float invH = 1.0f / static_cast<float>(h);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 64),
                      [&](const tbb::blocked_range<std::size_t>& r) {
      if (stop.load(std::memory_order_relaxed)) return;
      if (progress && !progress->poll(0.7f + 0.1f * static_cast<float>(r.begin()) /
                                                 static_cast<float>(leaves.size()))) {
        stop = true;
        return;
      }
      openvdb::tree::ValueAccessor<const openvdb::Int32Tree> idx(indexGrid->tree());
      std::uint64_t cand = 0, fst = 0;
      std::vector<Hit>& myHits = localHits.local();
      std::vector<Pending>& myPending = localPending.local();
      for (std::size_t li = r.begin(); li < r.end(); ++li) {
        const LeafT* leaf = leaves[li];
        for (auto it = leaf->cbeginValueOn(); it; ++it) {
          const openvdb::Coord ijk = it.getCoord();
          if (ijk.x() < 0 || ijk.y() < 0 || ijk.z() < 0 || ijk.x() >= res || ijk.y() >= res ||
              ijk.z() >= res) {
            continue;
          }
          const double d = static_cast<double>(*it * invH);
          if (d > kSqrt3Half + kVdbSlack) continue;
          const std::int32_t t = idx.getValue(ijk);
          if (t < 0 || static_cast<std::size_t>(t) >= soup.tris.size()) continue;
          ++cand;
          const auto tri = static_cast<std::uint32_t>(t);
          const Vec3d centre{ijk.x() + 0.5, ijk.y() + 0.5, ijk.z() + 0.5};
          const auto& tv = soup.tris[tri];
          const std::uint64_t code = geom::mortonEncode(static_cast<std::uint32_t>(ijk.x()),
                                                        static_cast<std::uint32_t>(ijk.y()),
                                                        static_cast<std::uint32_t>(ijk.z()));
          if (d <= 0.5 - kVdbSlack ||
              geom::triangleBoxOverlap(centre, halfCell, soup.points[tv[0]], soup.points[tv[1]],
                                       soup.points[tv[2]])) {
            myHits.push_back({code, tri});
            ++fst;
          } else {
            myPending.push_back({ijk, tri});
          }
        }
      }
      candidates += cand;
      fast += fst;
    });
    if (stop || (progress && progress->cancelled())) {
      return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
    }
    stats.candidates = candidates;
    stats.confirmed_fast = fast;
    dist.reset();
    indexGrid.reset();

    std::vector<Pending> pending;
    for (auto& v : localPending) {
      pending.insert(pending.end(), v.begin(), v.end());
      std::vector<Pending>().swap(v);
    }
    std::size_t total = 0;
    for (const auto& v : localHits) total += v.size();
    hits.reserve(total + pending.size());
    for (auto& v : localHits) {
      hits.insert(hits.end(), v.begin(), v.end());
      std::vector<Hit>().swap(v);
    }

    // Pass 2: candidates the closest triangle does not touch are tested against every triangle
    // whose bounding box covers them: each triangle visits the pending cells of its box (whole
    // 8^3 blocks without a pending cell, or that the triangle misses, are skipped).
    if (!pending.empty()) {
      IndexGrid::Ptr pendingGrid = IndexGrid::create(-1);
      {
        openvdb::tree::ValueAccessor<openvdb::Int32Tree> acc(pendingGrid->tree());
        for (std::size_t i = 0; i < pending.size(); ++i) {
          acc.setValueOn(pending[i].ijk, static_cast<std::int32_t>(i));
        }
      }
      std::vector<std::atomic<std::uint8_t>> on(pending.size());
      for (auto& v : on) v.store(0, std::memory_order_relaxed);
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, soup.tris.size(), 256),
                        [&](const tbb::blocked_range<std::size_t>& r) {
        if (stop.load(std::memory_order_relaxed)) return;
        if (progress && !progress->poll(0.8f + 0.1f * static_cast<float>(r.begin()) /
                                                   static_cast<float>(soup.tris.size()))) {
          stop = true;
          return;
        }
        openvdb::tree::ValueAccessor<const openvdb::Int32Tree> acc(pendingGrid->tree());
        for (std::size_t ti = r.begin(); ti < r.end(); ++ti) {
          const auto& tv = soup.tris[ti];
          const Vec3d& a = soup.points[tv[0]];
          const Vec3d& b = soup.points[tv[1]];
          const Vec3d& c = soup.points[tv[2]];
          std::int64_t lo64[3], hi64[3];
          if (!geom::triangleCellRange(a, b, c, 1.0, static_cast<std::int64_t>(res), lo64, hi64)) continue;
          std::int32_t lo[3], hi[3];
          for (int k = 0; k < 3; ++k) {
            lo[k] = static_cast<std::int32_t>(lo64[k]);
            hi[k] = static_cast<std::int32_t>(hi64[k]);
          }
          auto visitCells = [&](const std::int32_t* l, const std::int32_t* u) {
            for (std::int32_t z = l[2]; z <= u[2]; ++z)
              for (std::int32_t y = l[1]; y <= u[1]; ++y)
                for (std::int32_t x = l[0]; x <= u[0]; ++x) {
                  std::int32_t idx = -1;
                  if (!acc.probeValue(openvdb::Coord(x, y, z), idx) || idx < 0) continue;
                  auto& flag = on[static_cast<std::size_t>(idx)];
                  if (flag.load(std::memory_order_relaxed)) continue;
                  if (geom::triangleBoxOverlap(Vec3d{x + 0.5, y + 0.5, z + 0.5}, halfCell, a, b, c)) {
                    flag.store(1, std::memory_order_relaxed);
                  }
                }
          };
          const std::int64_t volume = std::int64_t{hi[0] - lo[0] + 1} * (hi[1] - lo[1] + 1) *
                                      (hi[2] - lo[2] + 1);
          if (volume <= 512) {
            visitCells(lo, hi);
            continue;
          }
          for (std::int32_t bz = lo[2] >> 3; bz <= hi[2] >> 3; ++bz)
            for (std::int32_t by = lo[1] >> 3; by <= hi[1] >> 3; ++by)
              for (std::int32_t bx = lo[0] >> 3; bx <= hi[0] >> 3; ++bx) {
                if (!acc.probeConstLeaf(openvdb::Coord(bx * 8, by * 8, bz * 8))) continue;
                const Vec3d bc{8.0 * bx + 4.0, 8.0 * by + 4.0, 8.0 * bz + 4.0};
                if (!geom::triangleBoxOverlap(bc, 4.0 + kOverlapEpsilon, a, b, c)) continue;
                const std::int32_t l[3] = {std::max(lo[0], bx * 8), std::max(lo[1], by * 8),
                                           std::max(lo[2], bz * 8)};
                const std::int32_t u[3] = {std::min(hi[0], bx * 8 + 7), std::min(hi[1], by * 8 + 7),
                                           std::min(hi[2], bz * 8 + 7)};
                visitCells(l, u);
              }
        }
      });
      if (stop || (progress && progress->cancelled())) {
        return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
      }
      for (std::size_t i = 0; i < pending.size(); ++i) {
        const auto& c = pending[i].ijk;
        if (on[i].load(std::memory_order_relaxed)) {
          hits.push_back({geom::mortonEncode(static_cast<std::uint32_t>(c.x()),
                                             static_cast<std::uint32_t>(c.y()),
                                             static_cast<std::uint32_t>(c.z())),
                          pending[i].tri});
          ++stats.confirmed_search;
        } else {
          ++stats.rejected;
        }
      }
    }
    stats.seconds_confirm = std::chrono::duration<double>(std::chrono::steady_clock::now() - tConfirm).count();
  } catch (const std::exception& e) {
    return Error::make(ErrorCode::Internal, std::string("OpenVDB voxelization failed: ") + e.what());
  }
  const auto tAttr = std::chrono::steady_clock::now();
  if (progress && !progress->poll(0.9f)) {
    return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
  }

  tbb::parallel_sort(hits.begin(), hits.end(),
                     [](const Hit& a, const Hit& b) { return a.morton < b.morton; });
  out->resize(hits.size());
  std::atomic<bool> stop{false};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, hits.size(), 4096),
                    [&](const tbb::blocked_range<std::size_t>& r) {
    if (stop.load(std::memory_order_relaxed)) return;
    if (progress && !progress->poll(0.9f + 0.1f * static_cast<float>(r.begin()) /
                                               static_cast<float>(hits.size()))) {
      stop = true;
      return;
    }
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      std::uint32_t x, y, z;
      geom::mortonDecode(hits[i].morton, &x, &y, &z);
      Leaf& leaf = (*out)[i];
      leaf.morton = hits[i].morton;
      transferAttributes(scene, soup, hits[i].tri, Vec3d{x + 0.5, y + 0.5, z + 0.5}, &leaf);
    }
  });
  if (stop || (progress && progress->cancelled())) {
    out->clear();
    return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
  }
  stats.seconds_attributes = std::chrono::duration<double>(std::chrono::steady_clock::now() - tAttr).count();
  if (statsOut) *statsOut = stats;
  return Error::ok();
}

}  // namespace svo::bake
