// Surface voxelization (directly per triangle, or through OpenVDB meshToVolume for comparison)
// with exact confirmation; attribute transfer. The contract is in svo/bake/voxelize.h.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <exception>
#include <limits>
#include <memory>
#include <string>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <openvdb/math/Proximity.h>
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

// CPU seconds of all the process's threads (the surface stage's cost; it runs alone).
double processCpuSeconds() {
  timespec ts{};
  if (clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts) != 0) return 0;
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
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

// ---- Surface cells, directly per triangle (the default) ----------------------------------------
// A cell is on when some triangle whose conservative cell range (geom::triangleCellRange) holds
// it passes the exact overlap test; its attribute triangle is the one OpenVDB's polygon index
// grid would hold there, recomputed without the grid. That index is, per voxel, the smallest
// (float squared distance, triangle index) pair over the triangles whose rasterization visited
// the voxel (VoxelizePolygons::updateDistance keeps the smaller float, equal floats keep the
// smaller index; combineData reduces the threads' grids the same way), each distance computed by
// openvdb::math::closestPointOnTriangleToPoint(a, c, b, centre) on the adapter's index-space
// points. Every triangle with d^2 <= 0.75 there visits the voxel (the voxels within sqrt(3)/2 of
// a triangle are 26-connected and its flood starts next to them), and an on cell has an
// overlapping triangle with d^2 <= 0.75, so the minimum over the triangles with float
// d^2 <= 0.75 is that index. Small meshes (under 1000 polygons) are rasterized by OpenVDB in
// midpoint-subdivided pieces, each with its own float distance: the pieces are reproduced here.
//
// Work is binned into aligned bricks of B^3 cells (B >= 16, at most 1024 bricks per axis):
// each brick keeps a dense scratch array and is processed alone, first the exact overlap tests
// of its triangles, then the distances of its on cells only; bricks in Morton order with their
// cells in Morton order are the whole grid in Morton order, so the result does not depend on
// which thread did what.

using OVec = openvdb::Vec3d;

constexpr std::size_t kVdbPolygonLimit = 1000;  // VoxelizePolygons::SubTask::POLYGON_LIMIT
constexpr double kVdbSubdivisionSize = 16.0;    // 2 * FloatTree::LeafNodeType::DIM
constexpr double kNearReach = 0.8661;           // > sqrt(0.75): OpenVDB's band, in voxels
constexpr std::uint8_t kTouched = 1, kOn = 2;
// Keys below this have float d^2 < 0.2499 (float bits of 0.2499f, shifted).
const std::uint64_t kQuarterKey = [] {
  const float q = 0.2499f;
  std::uint32_t bits;
  std::memcpy(&bits, &q, sizeof bits);
  return std::uint64_t{bits} << 32;
}();

// One distance primitive: a triangle in OpenVDB's index space (grid space - 0.5), or one of the
// midpoint pieces OpenVDB rasterizes instead of a large triangle of a small mesh.
struct DistPrim {
  OVec a, b, c;
  std::uint32_t tri;
};

// VoxelizePolygons::spawnTasks / SubTask: four midpoint pieces, recursively.
void subdividePrim(const DistPrim& p, int count, std::size_t polygons, std::vector<DistPrim>* out) {
  count -= 1;
  polygons *= 4;
  const OVec ac = (p.a + p.c) * 0.5, bc = (p.b + p.c) * 0.5, ab = (p.a + p.b) * 0.5;
  const DistPrim pieces[4] = {{p.a, ab, ac, p.tri}, {ab, bc, ac, p.tri}, {ab, p.b, bc, p.tri},
                              {ac, bc, p.c, p.tri}};
  for (const DistPrim& q : pieces) {
    if (count <= 0 || polygons >= kVdbPolygonLimit) {
      out->push_back(q);
    } else {
      subdividePrim(q, count, polygons, out);
    }
  }
}

// VoxelizePolygons::evalSubdivisionCount.
int vdbSubdivisionCount(const DistPrim& p) {
  double ext = 0;
  for (int k = 0; k < 3; ++k) {
    ext = std::max(ext, std::max(p.a[k], std::max(p.b[k], p.c[k])) -
                            std::min(p.a[k], std::min(p.b[k], p.c[k])));
  }
  return static_cast<int>(ext / kVdbSubdivisionSize);
}

// VoxelizePolygons::updateDistance's value at index-space voxel (x, y, z), bit for bit.
float vdbDistanceSq(const DistPrim& p, std::int64_t x, std::int64_t y, std::int64_t z) {
  OVec uvw;
  const OVec centre(static_cast<double>(x), static_cast<double>(y), static_cast<double>(z));
  return static_cast<float>(
      (centre - openvdb::math::closestPointOnTriangleToPoint(p.a, p.c, p.b, centre, uvw))
          .lengthSqr());
}

// The triangle's plane, to walk only the cells of each grid column that the plane's slab can
// reach (a necessary condition of both tests, so the walk skips nothing). Only used when the
// triangle is not a sliver (sin of its angle at a >= 1e-3), where the normal is accurate to far
// below the 1e-3 voxel margin; slivers walk their whole range.
struct Plane {
  bool ok = false;
  int d = 2, u = 0, v = 1;  // d: the normal's largest axis; columns run along it
  double n[3] = {0, 0, 0};
  double off = 0, len = 0, l1 = 0;  // n.a, |n|, |n|_1
};

Plane makePlane(const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  Plane p;
  const double e0[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
  const double e1[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
  p.n[0] = e0[1] * e1[2] - e0[2] * e1[1];
  p.n[1] = e0[2] * e1[0] - e0[0] * e1[2];
  p.n[2] = e0[0] * e1[1] - e0[1] * e1[0];
  const double nn = p.n[0] * p.n[0] + p.n[1] * p.n[1] + p.n[2] * p.n[2];
  const double s0 = e0[0] * e0[0] + e0[1] * e0[1] + e0[2] * e0[2];
  const double s1 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2];
  if (!(nn > 0) || !std::isfinite(nn) || !(nn >= 1e-6 * s0 * s1)) return p;
  p.ok = true;
  p.d = 0;
  for (int k = 1; k < 3; ++k) {
    if (std::fabs(p.n[k]) > std::fabs(p.n[p.d])) p.d = k;
  }
  p.u = (p.d + 1) % 3;
  p.v = (p.d + 2) % 3;
  p.off = p.n[0] * a[0] + p.n[1] * a[1] + p.n[2] * a[2];
  p.len = std::sqrt(nn);
  p.l1 = std::fabs(p.n[0]) + std::fabs(p.n[1]) + std::fabs(p.n[2]);
  return p;
}

// floor / ceil of |x| < 2^52 without the libm calls (x86-64's baseline has no SSE4.1 round).
inline std::int64_t floorToInt(double x) {
  const auto i = static_cast<std::int64_t>(x);
  return i - (static_cast<double>(i) > x);
}
inline std::int64_t ceilToInt(double x) {
  const auto i = static_cast<std::int64_t>(x);
  return i + (static_cast<double>(i) < x);
}

// Calls f(cell) for the cells of [lo, hi] (cells of edge `size` centred at j*size + c0 per axis)
// whose centre the plane's slab |n.(x - a)| <= reach can hold, with a margin of 1e-3 cells
// along each column; every cell of the box when the plane is not usable.
template <typename F>
void walkCells(const Plane& p, double reach, double size, double c0, const std::int64_t lo[3],
               const std::int64_t hi[3], F&& f) {
  std::int64_t cell[3];
  if (!p.ok) {
    for (cell[2] = lo[2]; cell[2] <= hi[2]; ++cell[2])
      for (cell[1] = lo[1]; cell[1] <= hi[1]; ++cell[1])
        for (cell[0] = lo[0]; cell[0] <= hi[0]; ++cell[0]) f(cell);
    return;
  }
  const double inv = 1.0 / p.n[p.d];
  const double invSize = 1.0 / size;  // size is a power of two: exact
  const double r = reach * std::fabs(inv);
  for (cell[p.v] = lo[p.v]; cell[p.v] <= hi[p.v]; ++cell[p.v]) {
    const double cv = static_cast<double>(cell[p.v]) * size + c0;
    for (cell[p.u] = lo[p.u]; cell[p.u] <= hi[p.u]; ++cell[p.u]) {
      const double cu = static_cast<double>(cell[p.u]) * size + c0;
      const double t0 = (p.off - p.n[p.u] * cu - p.n[p.v] * cv) * inv;
      if (!(std::fabs(t0) < 1e15)) continue;  // not finite: nothing in reach
      const double m = r + 1e-3 + 1e-9 * std::fabs(t0);
      const std::int64_t jl = std::max(lo[p.d], ceilToInt((t0 - m - c0) * invSize));
      const std::int64_t jh = std::min(hi[p.d], floorToInt((t0 + m - c0) * invSize));
      for (cell[p.d] = jl; cell[p.d] <= jh; ++cell[p.d]) f(cell);
    }
  }
}

// Cells whose index-space centre can be within sqrt(3)/2 of the primitive.
bool nearCellRange(const DistPrim& p, std::int64_t res, std::int64_t lo[3], std::int64_t hi[3]) {
  for (int k = 0; k < 3; ++k) {
    const double mn = std::min(p.a[k], std::min(p.b[k], p.c[k])) - kNearReach;
    const double mx = std::max(p.a[k], std::max(p.b[k], p.c[k])) + kNearReach;
    const double l = std::max(0.0, std::ceil(mn));
    const double h = std::min(static_cast<double>(res - 1), std::floor(mx));
    if (!(l <= h)) return false;
    lo[k] = static_cast<std::int64_t>(l);
    hi[k] = static_cast<std::int64_t>(h);
  }
  return true;
}

struct BrickScratch {
  std::vector<std::uint64_t> key;    // (float bits of d^2) << 32 | triangle
  std::vector<std::uint32_t> minOn;  // smallest overlapping triangle (fallback, see below)
  std::vector<std::uint8_t> state;
  std::vector<std::uint32_t> touched;  // linear indices with state != 0
  std::vector<std::uint32_t> codes;
};

// Only the cells of the region [rlo, rhi] (inclusive, cells) are produced: every range is clipped
// to it, so a cell of the region sees exactly the primitives it sees in a whole-grid run (the
// bricked bake, svo/bake/brick.h, relies on this for identical bytes).
// `polygons` is the whole scene's triangle count (OpenVDB's small-mesh rule depends on it), more
// than the soup's when the scene is one brick's share (Scene::whole_scene_triangles).
// The hits come out per brick, each brick's in Morton order and the bricks in Morton order (their
// concatenation is the whole result in Morton order, without a copy or a sort).
Error directHits(const Soup& soup, std::size_t polygons, std::int32_t res, double halfCell, const std::int64_t rlo[3],
                 const std::int64_t rhi[3], Progress* progress, std::vector<std::vector<Hit>>& brickHits,
                 VoxelizeStats* stats) {
  const std::size_t nTris = soup.tris.size();
  const auto res64 = static_cast<std::int64_t>(res);
  auto vdbPrim = [&](std::size_t t) {
    DistPrim p;
    const auto& tv = soup.tris[t];
    // SoupAdapter::getIndexSpacePoint.
    const Vec3d& a = soup.points[tv[0]];
    const Vec3d& b = soup.points[tv[1]];
    const Vec3d& c = soup.points[tv[2]];
    p.a = OVec(a[0] - 0.5, a[1] - 0.5, a[2] - 0.5);
    p.b = OVec(b[0] - 0.5, b[1] - 0.5, b[2] - 0.5);
    p.c = OVec(c[0] - 0.5, c[1] - 0.5, c[2] - 0.5);
    p.tri = static_cast<std::uint32_t>(t);
    return p;
  };
  // Large triangles of small meshes: OpenVDB's pieces, ids nTris.. in the bins.
  std::vector<std::uint8_t> subdivided;
  std::vector<DistPrim> pieces;
  if (polygons < kVdbPolygonLimit) {
    subdivided.assign(nTris, 0);
    for (std::size_t t = 0; t < nTris; ++t) {
      const DistPrim p = vdbPrim(t);
      const int count = vdbSubdivisionCount(p);
      if (count > 0) {
        subdivided[t] = 1;
        subdividePrim(p, count, polygons, &pieces);
      }
    }
  }
  const std::size_t nPrims = nTris + pieces.size();
  if (nPrims >= std::numeric_limits<std::uint32_t>::max()) {
    return Error::make(ErrorCode::OverBudget, "too many triangles for the voxelizer's bins");
  }
  int brickBits = 4;
  while ((res64 >> brickBits) > 1024) ++brickBits;
  if ((std::int64_t{1} << brickBits) > res64) {
    brickBits = 0;
    while ((std::int64_t{1} << brickBits) < res64) ++brickBits;
  }
  const std::int64_t B = std::int64_t{1} << brickBits;

  auto toRegion = [&](std::int64_t lo[3], std::int64_t hi[3]) {
    for (int k = 0; k < 3; ++k) {
      lo[k] = std::max(lo[k], rlo[k]);
      hi[k] = std::min(hi[k], rhi[k]);
      if (lo[k] > hi[k]) return false;
    }
    return true;
  };
  auto wholeRange = [&](std::size_t id, std::int64_t lo[3], std::int64_t hi[3]) {
    if (id >= nTris) return nearCellRange(pieces[id - nTris], res64, lo, hi);
    const auto& tv = soup.tris[id];
    std::int64_t olo[3], ohi[3];
    const bool ov = geom::triangleCellRange(soup.points[tv[0]], soup.points[tv[1]],
                                            soup.points[tv[2]], 1.0, res64, olo, ohi);
    const bool ne = !subdivided.empty() && subdivided[id] ? false : nearCellRange(vdbPrim(id), res64, lo, hi);
    if (!ov) return ne;
    if (!ne) {
      for (int k = 0; k < 3; ++k) lo[k] = olo[k], hi[k] = ohi[k];
      return true;
    }
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], olo[k]), hi[k] = std::max(hi[k], ohi[k]);
    return true;
  };
  auto primRange = [&](std::size_t id, std::int64_t lo[3], std::int64_t hi[3]) {
    return wholeRange(id, lo, hi) && toRegion(lo, hi);
  };
  auto primPoints = [&](std::size_t id, Vec3d* a, Vec3d* b, Vec3d* c) {  // grid space
    if (id >= nTris) {
      const DistPrim& p = pieces[id - nTris];
      *a = {p.a[0] + 0.5, p.a[1] + 0.5, p.a[2] + 0.5};
      *b = {p.b[0] + 0.5, p.b[1] + 0.5, p.b[2] + 0.5};
      *c = {p.c[0] + 0.5, p.c[1] + 0.5, p.c[2] + 0.5};
      return;
    }
    const auto& tv = soup.tris[id];
    *a = soup.points[tv[0]];
    *b = soup.points[tv[1]];
    *c = soup.points[tv[2]];
  };

  // Bins: (brick Morton code << 32 | primitive), sorted.
  std::atomic<bool> stop{false};
  std::vector<std::uint64_t> bins;
  {
    tbb::enumerable_thread_specific<std::vector<std::uint64_t>> local;
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nPrims, 1024),
                      [&](const tbb::blocked_range<std::size_t>& r) {
      if (stop.load(std::memory_order_relaxed)) return;
      if (progress && !progress->poll(0.2f * static_cast<float>(r.begin()) /
                                      static_cast<float>(nPrims))) {
        stop = true;
        return;
      }
      std::vector<std::uint64_t>& out = local.local();
      for (std::size_t id = r.begin(); id < r.end(); ++id) {
        std::int64_t lo[3], hi[3];
        if (!primRange(id, lo, hi)) continue;
        std::int64_t blo[3], bhi[3];
        bool one = true;
        for (int k = 0; k < 3; ++k) {
          blo[k] = lo[k] >> brickBits;
          bhi[k] = hi[k] >> brickBits;
          one = one && blo[k] == bhi[k];
        }
        if (one) {
          out.push_back(geom::mortonEncode(static_cast<std::uint32_t>(blo[0]),
                                           static_cast<std::uint32_t>(blo[1]),
                                           static_cast<std::uint32_t>(blo[2])) << 32 | id);
          continue;
        }
        // Several bricks: only those the primitive comes within one cell of (that holds every
        // cell either test can accept); the walk skips brick columns the plane cannot reach.
        Vec3d a, b, c;
        primPoints(id, &a, &b, &c);
        const Plane plane = makePlane(a, b, c);
        const double half = 0.5 * static_cast<double>(B) + 1.0;
        walkCells(plane, half * plane.l1, static_cast<double>(B), 0.5 * static_cast<double>(B),
                  blo, bhi, [&](const std::int64_t* bc) {
          const double bs = static_cast<double>(B);
          const Vec3d centre{(static_cast<double>(bc[0]) + 0.5) * bs,
                             (static_cast<double>(bc[1]) + 0.5) * bs,
                             (static_cast<double>(bc[2]) + 0.5) * bs};
          if (!geom::triangleBoxOverlap(centre, half, a, b, c)) return;
          out.push_back(geom::mortonEncode(static_cast<std::uint32_t>(bc[0]),
                                           static_cast<std::uint32_t>(bc[1]),
                                           static_cast<std::uint32_t>(bc[2])) << 32 | id);
        });
      }
    });
    if (stop || (progress && progress->cancelled())) {
      return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
    }
    std::size_t total = 0;
    for (const auto& v : local) total += v.size();
    bins.reserve(total);
    for (auto& v : local) {
      bins.insert(bins.end(), v.begin(), v.end());
      std::vector<std::uint64_t>().swap(v);
    }
  }
  tbb::parallel_sort(bins.begin(), bins.end());
  std::vector<std::size_t> starts;
  for (std::size_t i = 0; i < bins.size(); ++i) {
    if (i == 0 || (bins[i] >> 32) != (bins[i - 1] >> 32)) starts.push_back(i);
  }
  starts.push_back(bins.size());
  const std::size_t nBricks = starts.size() - 1;

  const std::size_t cellsPerBrick = static_cast<std::size_t>(B * B * B);
  tbb::enumerable_thread_specific<BrickScratch> scratch([&] {
    BrickScratch s;
    s.key.resize(cellsPerBrick);
    s.minOn.resize(cellsPerBrick);
    s.state.assign(cellsPerBrick, 0);
    return s;
  });
  brickHits.assign(nBricks, {});
  std::atomic<std::uint64_t> candidates{0}, fallbacks{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nBricks, 1),
                    [&](const tbb::blocked_range<std::size_t>& r) {
    if (stop.load(std::memory_order_relaxed)) return;
    if (progress && !progress->poll(0.2f + 0.7f * static_cast<float>(r.begin()) /
                                               static_cast<float>(nBricks))) {
      stop = true;
      return;
    }
    BrickScratch& s = scratch.local();
    std::uint64_t cand = 0, fb = 0;
    for (std::size_t bi = r.begin(); bi < r.end(); ++bi) {
      const std::uint64_t brick = bins[starts[bi]] >> 32;
      std::uint32_t bx, by, bz;
      geom::mortonDecode(brick, &bx, &by, &bz);
      const std::int64_t base[3] = {std::int64_t{bx} * B, std::int64_t{by} * B, std::int64_t{bz} * B};
      auto local = [&](const std::int64_t* cell) {
        return static_cast<std::uint32_t>((cell[0] - base[0]) +
                                          B * ((cell[1] - base[1]) + B * (cell[2] - base[2])));
      };
      auto clip = [&](std::int64_t lo[3], std::int64_t hi[3]) {
        for (int k = 0; k < 3; ++k) {
          lo[k] = std::max(lo[k], std::max(base[k], rlo[k]));
          hi[k] = std::min(hi[k], std::min(base[k] + B - 1, rhi[k]));
          if (lo[k] > hi[k]) return false;
        }
        return true;
      };
      auto updateKey = [&](const DistPrim& p, const std::int64_t* cell, std::uint32_t li) {
        const float d2 = vdbDistanceSq(p, cell[0], cell[1], cell[2]);
        if (!(d2 <= 0.75f)) return;
        std::uint32_t bits;
        std::memcpy(&bits, &d2, sizeof bits);
        s.key[li] = std::min(s.key[li], std::uint64_t{bits} << 32 | p.tri);
      };
      // 1. Exact overlap tests: which cells are on (and, without pieces, the overlapping
      // triangles' distances).
      for (std::size_t i = starts[bi]; i < starts[bi + 1]; ++i) {
        const std::size_t id = bins[i] & 0xFFFFFFFFu;
        if (id >= nTris) continue;
        const auto& tv = soup.tris[id];
        const Vec3d& a = soup.points[tv[0]];
        const Vec3d& b = soup.points[tv[1]];
        const Vec3d& c = soup.points[tv[2]];
        std::int64_t lo[3], hi[3];
        if (!geom::triangleCellRange(a, b, c, 1.0, res64, lo, hi) || !clip(lo, hi)) continue;
        const Plane plane = makePlane(a, b, c);
        const auto tri = static_cast<std::uint32_t>(id);
        const DistPrim prim = vdbPrim(id);  // index space, for the distances below
        walkCells(plane, halfCell * plane.l1, 1.0, 0.5, lo, hi, [&](const std::int64_t* cell) {
          const std::uint32_t li = local(cell);
          if (s.state[li] == 0) {
            s.state[li] = kTouched;
            s.key[li] = ~std::uint64_t{0};
            s.minOn[li] = ~std::uint32_t{0};
            s.touched.push_back(li);
          }
          if (geom::triangleBoxOverlap(Vec3d{static_cast<double>(cell[0]) + 0.5,
                                             static_cast<double>(cell[1]) + 0.5,
                                             static_cast<double>(cell[2]) + 0.5},
                                       halfCell, a, b, c)) {
            s.state[li] |= kOn;
            s.minOn[li] = std::min(s.minOn[li], tri);
            if (pieces.empty()) updateKey(prim, cell, li);
          }
        });
      }
      cand += s.touched.size();
      // 2. OpenVDB's closest triangle of the on cells.
      for (std::size_t i = starts[bi]; i < starts[bi + 1]; ++i) {
        const std::size_t id = bins[i] & 0xFFFFFFFFu;
        if (id < nTris && !subdivided.empty() && subdivided[id]) continue;
        const DistPrim p = id < nTris ? vdbPrim(id) : pieces[id - nTris];
        std::int64_t lo[3], hi[3];
        if (!nearCellRange(p, res64, lo, hi) || !clip(lo, hi)) continue;
        // The plane in index space: cells are centred on their indices (size 1, offset 0).
        const Plane plane = makePlane(Vec3d{p.a[0], p.a[1], p.a[2]}, Vec3d{p.b[0], p.b[1], p.b[2]},
                                      Vec3d{p.c[0], p.c[1], p.c[2]});
        walkCells(plane, kNearReach * plane.len, 1.0, 0.0, lo, hi, [&](const std::int64_t* cell) {
          const std::uint32_t li = local(cell);
          if (!(s.state[li] & kOn)) return;
          // A triangle within 1/2 voxel of the centre overlaps the cell (the ball lies inside),
          // so one that does not is at d^2 >= 1/4: an overlapping triangle below that (its
          // distance is in the key already, step 1) cannot be beaten by the others. Pieces
          // have no distance from step 1.
          if (pieces.empty() && s.key[li] < kQuarterKey) return;
          updateKey(p, cell, li);
        });
      }
      // 3. The on cells in Morton order.
      s.codes.clear();
      for (const std::uint32_t li : s.touched) {
        if (s.state[li] & kOn) {
          const auto lx = static_cast<std::uint32_t>(li % B);
          const auto ly = static_cast<std::uint32_t>((li / B) % B);
          const auto lz = static_cast<std::uint32_t>(li / (B * B));
          s.codes.push_back(static_cast<std::uint32_t>(geom::mortonEncode(lx, ly, lz)));
        }
      }
      std::sort(s.codes.begin(), s.codes.end());
      std::vector<Hit>& out = brickHits[bi];
      out.reserve(s.codes.size());
      for (const std::uint32_t code : s.codes) {
        std::uint32_t lx, ly, lz;
        geom::mortonDecode(code, &lx, &ly, &lz);
        const std::uint32_t li = static_cast<std::uint32_t>(lx + B * (ly + B * lz));
        std::uint32_t tri = static_cast<std::uint32_t>(s.key[li] & 0xFFFFFFFFu);
        // An overlapping triangle has d^2 <= 0.75 up to rounding far below a float ulp, so this
        // is not expected; the overlapping triangle is then the best guess at OpenVDB's.
        if (s.key[li] == ~std::uint64_t{0}) {
          tri = s.minOn[li];
          ++fb;
        }
        out.push_back({brick << (3 * brickBits) | code, tri});
      }
      for (const std::uint32_t li : s.touched) s.state[li] = 0;
      s.touched.clear();
    }
    candidates += cand;
    fallbacks += fb;
  });
  if (stop || (progress && progress->cancelled())) {
    return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
  }
  std::vector<std::uint64_t>().swap(bins);
  std::size_t total = 0;
  for (const auto& v : brickHits) total += v.size();
  stats->candidates = candidates;
  stats->confirmed_search = total;
  stats->rejected = stats->candidates - total;
  stats->closest_fallbacks = fallbacks;
  return Error::ok();
}

// ---- Surface cells through meshToVolume (the previous method, kept for comparison) ---------------
Error meshToVolumeHits(const Soup& soup, const GridSpec& grid, std::int32_t res, double halfCell,
                       Progress* progress, std::vector<Hit>& hits, VoxelizeStats* statsOut) {
  openvdb::initialize();
  using IndexGrid = openvdb::Int32Grid;
  VoxelizeStats& stats = *statsOut;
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
  return Error::ok();
}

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
  // One brick's share of a scene (svo/bake/brick.h): count the whole scene's skipped triangles,
  // as a run over the whole scene does.
  stats.degenerate_triangles += scene.whole_scene_degenerate;
  if (options.mesh_to_volume && scene.whole_scene_triangles > 0) {
    return Error::make(ErrorCode::Unsupported,
                       "the meshToVolume method (SVO_BAKE_MESH_TO_VOLUME) needs the whole scene, not one brick's "
                       "triangles (OpenVDB's rasterization depends on the whole mesh)");
  }
  const auto res = static_cast<std::int32_t>(std::min<std::uint32_t>(grid.resolution, 1u << 30));
  const double halfCell = 0.5 + kOverlapEpsilon;

  // The cells to produce: the whole grid, or VoxelizeOptions::region.
  std::int64_t rlo[3], rhi[3];
  for (int k = 0; k < 3; ++k) {
    rlo[k] = 0;
    rhi[k] = res - 1;
    if (options.region) {
      rlo[k] = std::max<std::int64_t>(rlo[k], options.region_lo[k]);
      rhi[k] = std::min<std::int64_t>(rhi[k], options.region_hi[k]);
    }
  }
  const auto tSurface = std::chrono::steady_clock::now();
  const double cpuSurface = processCpuSeconds();
  // The on cells in runs, each sorted by Morton code, the runs in order (the direct method's
  // bricks; meshToVolume's one sorted run).
  std::vector<std::vector<Hit>> runs;
  std::vector<Hit> hits;
  if (options.mesh_to_volume) {
    if (Error e = meshToVolumeHits(soup, grid, res, halfCell, progress, hits, &stats)) return e;
    if (options.region) {
      // meshToVolume works on the whole grid: the region's cells are kept afterwards.
      hits.erase(std::remove_if(hits.begin(), hits.end(), [&](const Hit& h) {
                   std::uint32_t c[3];
                   geom::mortonDecode(h.morton, &c[0], &c[1], &c[2]);
                   for (int k = 0; k < 3; ++k)
                     if (c[k] < rlo[k] || c[k] > rhi[k]) return true;
                   return false;
                 }), hits.end());
    }
  } else {
    try {
      const std::size_t polygons = std::max<std::size_t>(soup.tris.size(), scene.whole_scene_triangles);
      if (Error e = directHits(soup, polygons, res, halfCell, rlo, rhi, progress, runs, &stats)) return e;
    } catch (const std::bad_alloc&) {
      return Error::make(ErrorCode::OverBudget, "out of memory finding the surface cells");
    }
  }
  stats.seconds_surface =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - tSurface).count();
  stats.cpu_seconds_surface = processCpuSeconds() - cpuSurface;
  const auto tAttr = std::chrono::steady_clock::now();
  if (progress && !progress->poll(0.9f)) {
    return Error::make(ErrorCode::Cancelled, "voxelization cancelled");
  }

  if (options.mesh_to_volume) {
    tbb::parallel_sort(hits.begin(), hits.end(),
                       [](const Hit& a, const Hit& b) { return a.morton < b.morton; });
    runs.push_back(std::move(hits));
  }
  // runStart[k]: the index of run k's first leaf.
  std::vector<std::size_t> runStart(runs.size() + 1, 0);
  for (std::size_t k = 0; k < runs.size(); ++k) runStart[k + 1] = runStart[k] + runs[k].size();
  const std::size_t total = runStart.back();
  out->resize(total);
  std::atomic<bool> stop{false};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, total, 4096),
                    [&](const tbb::blocked_range<std::size_t>& r) {
    if (stop.load(std::memory_order_relaxed)) return;
    if (progress && !progress->poll(0.9f + 0.1f * static_cast<float>(r.begin()) /
                                               static_cast<float>(total))) {
      stop = true;
      return;
    }
    std::size_t k = static_cast<std::size_t>(std::upper_bound(runStart.begin(), runStart.end(), r.begin()) -
                                             runStart.begin()) - 1;
    for (std::size_t i = r.begin(); i < r.end(); ++i) {
      while (i >= runStart[k + 1]) ++k;
      const Hit& hit = runs[k][i - runStart[k]];
      std::uint32_t x, y, z;
      geom::mortonDecode(hit.morton, &x, &y, &z);
      Leaf& leaf = (*out)[i];
      leaf.morton = hit.morton;
      transferAttributes(scene, soup, hit.tri, Vec3d{x + 0.5, y + 0.5, z + 0.5}, &leaf);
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
