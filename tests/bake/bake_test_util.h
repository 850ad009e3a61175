// Shared helpers of the bake tests: analytic scenes built in code and a brute-force conservative
// voxelizer (per triangle, every cell of its bounding box, exact SAT) to compare against.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <set>
#include <vector>

#include "svo/bake/scene.h"
#include "svo/bake/voxelize.h"

namespace svo::bake::testutil {

inline void updateBounds(Scene* s) {
  bool first = true;
  std::uint64_t tris = 0;
  for (const auto& p : s->parts) {
    tris += p.triangles.size();
    for (const auto& v : p.positions) {
      for (int a = 0; a < 3; ++a) {
        if (first || v[a] < s->bounds_min[a]) s->bounds_min[a] = v[a];
        if (first || v[a] > s->bounds_max[a]) s->bounds_max[a] = v[a];
      }
      first = false;
    }
  }
  s->stats.triangles = tris;
  s->stats.meshes = s->parts.size();
}

// Axis-aligned box [lo, hi] (per axis), 12 triangles wound outward, no normals.
inline Scene boxScene(std::array<float, 3> lo, std::array<float, 3> hi) {
  Scene s;
  MeshPart p;
  for (int i = 0; i < 8; ++i) {
    p.positions.push_back({(i & 1) ? hi[0] : lo[0], (i & 2) ? hi[1] : lo[1], (i & 4) ? hi[2] : lo[2]});
  }
  const std::uint32_t q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                 {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    p.triangles.push_back({f[0], f[1], f[2]});
    p.triangles.push_back({f[0], f[2], f[3]});
  }
  p.name = "box";
  s.parts.push_back(p);
  updateBounds(&s);
  return s;
}
inline Scene boxScene(float lo, float hi) { return boxScene({lo, lo, lo}, {hi, hi, hi}); }

// UV sphere with smooth (radial) vertex normals.
inline Scene sphereScene(double r, int stacks, int slices, std::array<double, 3> c = {0, 0, 0}) {
  Scene s;
  MeshPart p;
  const double pi = 3.14159265358979323846;
  for (int i = 0; i <= stacks; ++i) {
    const double th = pi * i / stacks;
    for (int j = 0; j < slices; ++j) {
      const double ph = 2 * pi * j / slices;
      const double n[3] = {std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)};
      p.positions.push_back({static_cast<float>(c[0] + r * n[0]), static_cast<float>(c[1] + r * n[1]),
                             static_cast<float>(c[2] + r * n[2])});
      p.normals.push_back({static_cast<float>(n[0]), static_cast<float>(n[1]), static_cast<float>(n[2])});
    }
  }
  auto id = [&](int i, int j) { return static_cast<std::uint32_t>(i * slices + (j % slices)); };
  for (int i = 0; i < stacks; ++i) {
    for (int j = 0; j < slices; ++j) {
      if (i > 0) p.triangles.push_back({id(i, j), id(i + 1, j), id(i, j + 1)});
      if (i + 1 < stacks) p.triangles.push_back({id(i, j + 1), id(i + 1, j), id(i + 1, j + 1)});
    }
  }
  p.name = "sphere";
  s.parts.push_back(p);
  updateBounds(&s);
  return s;
}

inline geom::Vec3d toGrid(const GridSpec& g, const std::array<float, 3>& p) {
  return {(double(p[0]) - g.origin[0]) / g.voxel_size, (double(p[1]) - g.origin[1]) / g.voxel_size,
          (double(p[2]) - g.origin[2]) / g.voxel_size};
}

// Every cell (Morton code) whose closed box intersects a non-degenerate triangle (exact SAT,
// half size exactly 0.5), by enumerating each triangle's bounding box of cells.
inline std::set<std::uint64_t> bruteForceCells(const Scene& s, const GridSpec& g) {
  std::set<std::uint64_t> out;
  const auto res = static_cast<long>(g.resolution);
  for (const auto& part : s.parts) {
    for (const auto& t : part.triangles) {
      const geom::Vec3d a = toGrid(g, part.positions[t[0]]);
      const geom::Vec3d b = toGrid(g, part.positions[t[1]]);
      const geom::Vec3d c = toGrid(g, part.positions[t[2]]);
      const geom::Vec3d u{b[0] - a[0], b[1] - a[1], b[2] - a[2]}, v{c[0] - a[0], c[1] - a[1], c[2] - a[2]};
      const geom::Vec3d n{u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
      if (n[0] == 0 && n[1] == 0 && n[2] == 0) continue;  // degenerate: not part of the surface
      long lo[3], hi[3];
      for (int k = 0; k < 3; ++k) {
        lo[k] = std::max(0L, static_cast<long>(std::floor(std::min({a[k], b[k], c[k]}))) - 1);
        hi[k] = std::min(res - 1, static_cast<long>(std::floor(std::max({a[k], b[k], c[k]}))) + 1);
      }
      for (long z = lo[2]; z <= hi[2]; ++z)
        for (long y = lo[1]; y <= hi[1]; ++y)
          for (long x = lo[0]; x <= hi[0]; ++x) {
            if (geom::triangleBoxOverlap({double(x) + 0.5, double(y) + 0.5, double(z) + 0.5}, 0.5, a, b, c)) {
              out.insert(geom::mortonEncode(static_cast<std::uint32_t>(x), static_cast<std::uint32_t>(y),
                                            static_cast<std::uint32_t>(z)));
            }
          }
    }
  }
  return out;
}

// Distance (grid units) from p to the closest triangle of the scene.
inline double distanceToScene(const Scene& s, const GridSpec& g, const geom::Vec3d& p) {
  double best = 1e300;
  for (const auto& part : s.parts) {
    for (const auto& t : part.triangles) {
      geom::Vec3d bary;
      const geom::Vec3d q = geom::closestPointOnTriangle(p, toGrid(g, part.positions[t[0]]),
                                                         toGrid(g, part.positions[t[1]]),
                                                         toGrid(g, part.positions[t[2]]), &bary);
      const double d = std::sqrt((q[0] - p[0]) * (q[0] - p[0]) + (q[1] - p[1]) * (q[1] - p[1]) +
                                 (q[2] - p[2]) * (q[2] - p[2]));
      best = std::min(best, d);
    }
  }
  return best;
}

}  // namespace svo::bake::testutil
