// Voxelization fidelity: exact set by brute-force triangle/box overlap, two-sided Hausdorff
// distance and normal error (fidelity.h).
#include "svo/reference/fidelity.h"

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

namespace svo::reference {

using bake::Error;
using bake::ErrorCode;
using bake::geom::Vec3d;

namespace {

constexpr double kPi = 3.14159265358979323846;

bool isPowerOfTwo(std::uint32_t v) { return v != 0 && (v & (v - 1)) == 0; }

Error checkGrid(const bake::GridSpec& grid) {
  if (!isPowerOfTwo(grid.resolution) || grid.resolution > bake::kMaxResolution || !(grid.voxel_size > 0) ||
      !std::isfinite(grid.voxel_size))
    return Error::make(ErrorCode::InvalidArgument, "invalid grid");
  return Error::ok();
}

// A triangle in grid space, non-degenerate.
struct GridTri {
  Vec3d a, b, c;
};

// Every non-degenerate triangle of the scene in grid space, in scene order (parts, triangles).
std::vector<GridTri> gridTriangles(const bake::Scene& scene, const bake::GridSpec& grid) {
  std::vector<GridTri> out;
  const double h = grid.voxel_size;
  for (const bake::MeshPart& p : scene.parts) {
    for (const auto& t : p.triangles) {
      GridTri g;
      Vec3d* v[3] = {&g.a, &g.b, &g.c};
      for (int k = 0; k < 3; ++k)
        for (int ax = 0; ax < 3; ++ax)
          (*v[k])[ax] = (static_cast<double>(p.positions[t[k]][ax]) - grid.origin[ax]) / h;
      const double ux = g.b[0] - g.a[0], uy = g.b[1] - g.a[1], uz = g.b[2] - g.a[2];
      const double vx = g.c[0] - g.a[0], vy = g.c[1] - g.a[1], vz = g.c[2] - g.a[2];
      const double cx = uy * vz - uz * vy, cy = uz * vx - ux * vz, cz = ux * vy - uy * vx;
      if (!(cx * cx + cy * cy + cz * cz > 0)) continue;
      out.push_back(g);
    }
  }
  return out;
}

Vec3d cross(const Vec3d& u, const Vec3d& v) {
  return {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
}
Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }

// Cells of the triangle's overlap, appended to *out (Morton codes, may repeat across triangles).
void triangleCells(const GridTri& t, std::int64_t res, std::vector<std::uint64_t>* out) {
  const double eps = bake::kOverlapEpsilon;
  const double half = 0.5 + eps;
  constexpr double kSlack = 1e-9;  // rounding in the column bounds below (only ever adds tests)
  std::int64_t lo[3], hi[3];
  double mn[3], mx[3];
  for (int k = 0; k < 3; ++k) {
    mn[k] = std::min(t.a[k], std::min(t.b[k], t.c[k]));
    mx[k] = std::max(t.a[k], std::max(t.b[k], t.c[k]));
    lo[k] = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(mn[k] - 1.0 - eps - kSlack)));
    hi[k] = std::min<std::int64_t>(res - 1, static_cast<std::int64_t>(std::floor(mx[k] + eps + kSlack)));
    if (lo[k] > hi[k]) return;
  }
  const Vec3d n = cross(sub(t.b, t.a), sub(t.c, t.a));
  int k = 0;
  for (int ax = 1; ax < 3; ++ax)
    if (std::fabs(n[ax]) > std::fabs(n[k])) k = ax;
  const int u = (k + 1) % 3, v = (k + 2) % 3;
  const double d = n[0] * t.a[0] + n[1] * t.a[1] + n[2] * t.a[2];
  for (std::int64_t iu = lo[u]; iu <= hi[u]; ++iu) {
    for (std::int64_t iv = lo[v]; iv <= hi[v]; ++iv) {
      double wmin = std::numeric_limits<double>::infinity(), wmax = -wmin;
      for (int corner = 0; corner < 4; ++corner) {
        const double gu = static_cast<double>(iu) + ((corner & 1) ? 1.0 + eps : -eps);
        const double gv = static_cast<double>(iv) + ((corner & 2) ? 1.0 + eps : -eps);
        const double w = (d - n[u] * gu - n[v] * gv) / n[k];
        wmin = std::min(wmin, w);
        wmax = std::max(wmax, w);
      }
      wmin = std::max(wmin, mn[k]);
      wmax = std::min(wmax, mx[k]);
      const double tol = kSlack * (1.0 + std::fabs(wmin) + std::fabs(wmax));
      const std::int64_t k0 = std::max(lo[k], static_cast<std::int64_t>(std::ceil(wmin - 1.0 - eps - tol)));
      const std::int64_t k1 = std::min(hi[k], static_cast<std::int64_t>(std::floor(wmax + eps + tol)));
      for (std::int64_t ik = k0; ik <= k1; ++ik) {
        std::int64_t cell[3];
        cell[k] = ik;
        cell[u] = iu;
        cell[v] = iv;
        const Vec3d centre{static_cast<double>(cell[0]) + 0.5, static_cast<double>(cell[1]) + 0.5,
                           static_cast<double>(cell[2]) + 0.5};
        if (bake::geom::triangleBoxOverlap(centre, half, t.a, t.b, t.c))
          out->push_back(bake::geom::mortonEncode(static_cast<std::uint32_t>(cell[0]), static_cast<std::uint32_t>(cell[1]),
                                                  static_cast<std::uint32_t>(cell[2])));
      }
    }
  }
}

// Distance (grid units) from g to the nearest cell of the sorted set, searched up to `radius`
// rings around the cell holding g.
double distanceToSet(const Vec3d& g, const std::vector<std::uint64_t>& set, std::int64_t res, std::int64_t radius) {
  std::int64_t c0[3];
  for (int a = 0; a < 3; ++a)
    c0[a] = std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(g[a])), 0, res - 1);
  double best2 = std::numeric_limits<double>::infinity();
  for (std::int64_t r = 0; r <= radius; ++r) {
    for (std::int64_t dz = -r; dz <= r; ++dz) {
      for (std::int64_t dy = -r; dy <= r; ++dy) {
        for (std::int64_t dx = -r; dx <= r; ++dx) {
          if (std::max({std::llabs(dx), std::llabs(dy), std::llabs(dz)}) != r) continue;
          const std::int64_t c[3] = {c0[0] + dx, c0[1] + dy, c0[2] + dz};
          if (c[0] < 0 || c[1] < 0 || c[2] < 0 || c[0] >= res || c[1] >= res || c[2] >= res) continue;
          double d2 = 0.0;
          for (int a = 0; a < 3; ++a) {
            const double lo = static_cast<double>(c[a]), hi = lo + 1.0;
            const double e = g[a] < lo ? lo - g[a] : (g[a] > hi ? g[a] - hi : 0.0);
            d2 += e * e;
          }
          if (d2 >= best2) continue;
          const std::uint64_t m = bake::geom::mortonEncode(static_cast<std::uint32_t>(c[0]), static_cast<std::uint32_t>(c[1]),
                                                           static_cast<std::uint32_t>(c[2]));
          if (std::binary_search(set.begin(), set.end(), m)) best2 = d2;
        }
      }
    }
    // Cells of ring r + 1 are at least r away from any point of cell c0's closed box.
    const double rr = static_cast<double>(r);
    if (best2 <= rr * rr) break;
  }
  const double best = std::sqrt(best2);
  return std::min(best, static_cast<double>(radius + 1));
}

}  // namespace

Error exactSurfaceVoxels(const bake::Scene& scene, const bake::GridSpec& grid, std::vector<std::uint64_t>* mortons) {
  mortons->clear();
  if (Error e = checkGrid(grid)) return e;
  const std::vector<GridTri> tris = gridTriangles(scene, grid);
  if (tris.empty()) return Error::make(ErrorCode::InvalidInput, "scene has no non-degenerate triangles");
  const auto res = static_cast<std::int64_t>(grid.resolution);
  tbb::enumerable_thread_specific<std::vector<std::uint64_t>> local;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, tris.size(), 64), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<std::uint64_t>& out = local.local();
    for (std::size_t i = r.begin(); i != r.end(); ++i) triangleCells(tris[i], res, &out);
  });
  for (const auto& v : local) mortons->insert(mortons->end(), v.begin(), v.end());
  tbb::parallel_sort(mortons->begin(), mortons->end());
  mortons->erase(std::unique(mortons->begin(), mortons->end()), mortons->end());
  return Error::ok();
}

Error measureFidelity(const MeshReference& mesh, const bake::GridSpec& grid, const std::vector<bake::Leaf>& leaves,
                      const FidelityOptions& options, FidelityReport* report) {
  *report = FidelityReport{};
  if (Error e = checkGrid(grid)) return e;
  if (mesh.empty()) return Error::make(ErrorCode::InvalidInput, "empty mesh reference");
  const auto res = static_cast<std::int64_t>(grid.resolution);
  std::vector<std::uint64_t> set(leaves.size());
  for (std::size_t i = 0; i < leaves.size(); ++i) {
    std::uint32_t x, y, z;
    bake::geom::mortonDecode(leaves[i].morton, &x, &y, &z);
    if (x >= grid.resolution || y >= grid.resolution || z >= grid.resolution ||
        bake::geom::mortonEncode(x, y, z) != leaves[i].morton)
      return Error::make(ErrorCode::InvalidArgument, "leaf " + std::to_string(i) + " lies outside the grid");
    set[i] = leaves[i].morton;
  }
  tbb::parallel_sort(set.begin(), set.end());
  if (std::adjacent_find(set.begin(), set.end()) != set.end())
    return Error::make(ErrorCode::InvalidArgument, "a leaf appears twice");
  report->voxels = set.size();

  // Completeness.
  std::vector<std::uint64_t> exact;
  if (Error e = exactSurfaceVoxels(mesh.scene(), grid, &exact)) return e;
  report->exact_voxels = exact.size();
  {
    std::size_t i = 0, j = 0;
    while (i < exact.size() || j < set.size()) {
      if (j == set.size() || (i < exact.size() && exact[i] < set[j])) {
        ++report->missing;
        ++i;
      } else if (i == exact.size() || set[j] < exact[i]) {
        ++report->extra;
        ++j;
      } else {
        ++i;
        ++j;
      }
    }
  }

  // Voxel centres to the mesh, and normal error.
  const double h = grid.voxel_size;
  const bake::Scene& scene = mesh.scene();
  std::vector<double> dist(leaves.size()), angle(leaves.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, leaves.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      std::uint32_t c[3];
      bake::geom::mortonDecode(leaves[i].morton, &c[0], &c[1], &c[2]);
      std::array<double, 3> p;
      for (int a = 0; a < 3; ++a) p[a] = grid.origin[a] + (static_cast<double>(c[a]) + 0.5) * h;
      const ClosestPoint cp = mesh.closest(p);
      dist[i] = cp.distance / h;
      const bake::MeshPart& part = scene.parts[cp.part];
      const auto& t = part.triangles[cp.triangle];
      Vec3d v[3];
      for (int k = 0; k < 3; ++k)
        for (int a = 0; a < 3; ++a) v[k][a] = part.positions[t[k]][a];
      const Vec3d n = cross(sub(v[1], v[0]), sub(v[2], v[0]));
      const double nl = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      const auto& ln = leaves[i].normal;
      const double ll = std::sqrt(double(ln[0]) * ln[0] + double(ln[1]) * ln[1] + double(ln[2]) * ln[2]);
      double cosA = 0.0;
      if (nl > 0 && ll > 0) cosA = (n[0] * ln[0] + n[1] * ln[1] + n[2] * ln[2]) / (nl * ll);
      angle[i] = std::acos(std::clamp(cosA, -1.0, 1.0)) * 180.0 / kPi;
    }
  });
  for (double d : dist) report->hausdorff_voxel_to_mesh = std::max(report->hausdorff_voxel_to_mesh, d);
  if (!angle.empty()) {
    double sum = 0.0;
    for (double a : angle) sum += a;
    report->normal_err_mean_deg = sum / static_cast<double>(angle.size());
    std::vector<double> sorted = angle;
    std::sort(sorted.begin(), sorted.end());
    const std::size_t rank = static_cast<std::size_t>(std::ceil(0.95 * static_cast<double>(sorted.size())));
    report->normal_err_p95_deg = sorted[std::max<std::size_t>(rank, 1) - 1];
  }

  // Mesh samples to the voxels.
  const std::vector<GridTri> tris = gridTriangles(scene, grid);
  tbb::combinable<double> worst([] { return 0.0; });
  tbb::combinable<std::uint64_t> samples([] { return std::uint64_t{0}; });
  const auto radius = static_cast<std::int64_t>(options.search_radius);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, tris.size(), 16), [&](const tbb::blocked_range<std::size_t>& r) {
    double& w = worst.local();
    std::uint64_t& ns = samples.local();
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      const GridTri& t = tris[i];
      const Vec3d n = cross(sub(t.b, t.a), sub(t.c, t.a));
      const double area = 0.5 * std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
      const double want = std::max(3.0, options.samples_per_voxel_area * area);
      std::int64_t m = 1;
      while (static_cast<double>((m + 1) * (m + 2) / 2) < want) ++m;
      const double inv = 1.0 / static_cast<double>(m);
      for (std::int64_t a = 0; a <= m; ++a) {
        for (std::int64_t b = 0; a + b <= m; ++b) {
          const double wb = static_cast<double>(a) * inv, wc = static_cast<double>(b) * inv, wa = 1.0 - wb - wc;
          const Vec3d g{wa * t.a[0] + wb * t.b[0] + wc * t.c[0], wa * t.a[1] + wb * t.b[1] + wc * t.c[1],
                        wa * t.a[2] + wb * t.b[2] + wc * t.c[2]};
          w = std::max(w, distanceToSet(g, set, res, radius));
          ++ns;
        }
      }
    }
  });
  report->hausdorff_mesh_to_voxel = worst.combine([](double a, double b) { return std::max(a, b); });
  report->mesh_samples = samples.combine([](std::uint64_t a, std::uint64_t b) { return a + b; });
  return Error::ok();
}

}  // namespace svo::reference
