// Test-only analytic voxelizer (see shapes.h).
#include "shapes.h"

#include "svo/format/slab.h"

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <unordered_set>
#include <vector>

namespace svo::test {

namespace {

std::uint64_t spread(std::uint64_t v) {
  std::uint64_t r = 0;
  for (unsigned b = 0; b < 21; ++b) r |= ((v >> b) & 1u) << (3 * b);
  return r;
}
std::uint64_t morton(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  return spread(x) | (spread(y) << 1) | (spread(z) << 2);
}
std::array<std::uint32_t, 3> unmorton(std::uint64_t m) {
  std::array<std::uint32_t, 3> p{0, 0, 0};
  for (unsigned b = 0; b < 21; ++b)
    for (unsigned a = 0; a < 3; ++a) p[a] |= static_cast<std::uint32_t>((m >> (3 * b + a)) & 1u) << b;
  return p;
}

struct Node {
  std::uint64_t code;
  std::array<float, 3> color;  // sRGB bytes as float (mean accumulates)
  std::array<float, 3> normal;
};

}  // namespace

format::Tree voxelize(std::uint32_t resolution, const std::array<float, 3>& origin, float voxel,
                      const LeafFn& sample) {
  std::uint32_t levels = 1;
  while ((1u << (levels - 1)) < resolution) ++levels;
  std::vector<std::vector<Node>> nodes(levels);
  for (std::uint32_t z = 0; z < resolution; ++z)
    for (std::uint32_t y = 0; y < resolution; ++y)
      for (std::uint32_t x = 0; x < resolution; ++x) {
        const std::array<float, 3> lo{origin[0] + static_cast<float>(x) * voxel, origin[1] + static_cast<float>(y) * voxel,
                                      origin[2] + static_cast<float>(z) * voxel};
        const std::array<float, 3> hi{lo[0] + voxel, lo[1] + voxel, lo[2] + voxel};
        const LeafSample s = sample(lo, hi);
        if (!s.occupied) continue;
        nodes[levels - 1].push_back({morton(x, y, z),
                                     {float(s.color[0]), float(s.color[1]), float(s.color[2])},
                                     s.normal});
      }
  auto& leaves = nodes[levels - 1];
  std::sort(leaves.begin(), leaves.end(), [](const Node& a, const Node& b) { return a.code < b.code; });

  format::Tree t;
  t.resolution = resolution;
  t.grid_origin[0] = origin[0];
  t.grid_origin[1] = origin[1];
  t.grid_origin[2] = origin[2];
  t.voxel_size = voxel;
  t.levels.resize(levels);
  std::vector<std::vector<std::uint8_t>> masks(levels);
  for (std::uint32_t l = levels - 1; l > 0; --l) {
    std::vector<Node>& parents = nodes[l - 1];
    std::vector<std::uint8_t>& pm = masks[l - 1];
    std::vector<std::array<float, 3>> csum, nsum;
    std::vector<int> cnt;
    for (const Node& c : nodes[l]) {
      const std::uint64_t pc = c.code >> 3;
      if (parents.empty() || parents.back().code != pc) {
        parents.push_back({pc, {0, 0, 0}, {0, 0, 0}});
        pm.push_back(0);
        csum.push_back({0, 0, 0});
        nsum.push_back({0, 0, 0});
        cnt.push_back(0);
      }
      pm.back() = static_cast<std::uint8_t>(pm.back() | (1u << (c.code & 7u)));
      const auto dn = format::decodeNormalOct16(format::encodeNormalOct16(c.normal[0], c.normal[1], c.normal[2]));
      for (int a = 0; a < 3; ++a) {
        csum.back()[static_cast<std::size_t>(a)] += std::round(c.color[static_cast<std::size_t>(a)]);
        nsum.back()[static_cast<std::size_t>(a)] += dn[static_cast<std::size_t>(a)];
      }
      ++cnt.back();
    }
    for (std::size_t i = 0; i < parents.size(); ++i) {
      for (std::size_t a = 0; a < 3; ++a) parents[i].color[a] = csum[i][a] / static_cast<float>(cnt[i]);
      float len = std::sqrt(nsum[i][0] * nsum[i][0] + nsum[i][1] * nsum[i][1] + nsum[i][2] * nsum[i][2]);
      if (len < 1e-6f) {
        nsum[i] = {0, 0, 1};
        len = 1;
      }
      for (std::size_t a = 0; a < 3; ++a) parents[i].normal[a] = nsum[i][a] / len;
    }
  }
  const auto& dirs = format::canonicalDirections();
  static const unsigned order[14] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13};
  for (std::uint32_t l = 0; l < levels; ++l) {
    format::LevelData& d = t.levels[l];
    for (const Node& nd : nodes[l]) {
      for (std::size_t a = 0; a < 3; ++a) d.colors.push_back(static_cast<std::uint8_t>(std::lround(nd.color[a])));
      d.normals.push_back(format::encodeNormalOct16(nd.normal[0], nd.normal[1], nd.normal[2]));
    }
    if (l + 1 == levels) continue;
    d.masks = masks[l];
    std::unordered_set<std::uint64_t> next;
    for (const Node& c : nodes[l + 1]) next.insert(c.code);
    const long side = 1L << (l + 1);
    for (std::size_t i = 0; i < nodes[l].size(); ++i) {
      for (unsigned slot = 0; slot < 8; ++slot) {
        if ((d.masks[i] >> slot) & 1u) continue;
        const auto p = unmorton((nodes[l][i].code << 3) | slot);
        std::uint8_t chosen = format::kFadeInPlace;
        for (unsigned k : order) {
          const auto& e = dirs[slot * format::kDirectionsPerSlot + k];
          long q[3];
          bool inside = true;
          for (int a = 0; a < 3; ++a) {
            q[a] = static_cast<long>(p[static_cast<std::size_t>(a)]) + std::lround(e[static_cast<std::size_t>(a)]);
            if (q[a] < 0 || q[a] >= side) inside = false;
          }
          if (!inside) continue;
          if (next.count(morton(std::uint32_t(q[0]), std::uint32_t(q[1]), std::uint32_t(q[2])))) {
            chosen = static_cast<std::uint8_t>(k);
            break;
          }
        }
        d.fade.push_back(chosen);
      }
    }
  }
  // Bounds: the occupied leaf cells' box.
  std::array<std::uint32_t, 3> mn{resolution, resolution, resolution}, mx{0, 0, 0};
  for (const Node& nd : leaves) {
    const auto p = unmorton(nd.code);
    for (std::size_t a = 0; a < 3; ++a) {
      mn[a] = std::min(mn[a], p[a]);
      mx[a] = std::max(mx[a], p[a] + 1);
    }
  }
  for (std::size_t a = 0; a < 3; ++a) {
    t.bounds_min[a] = origin[a] + static_cast<float>(mn[a]) * voxel;
    t.bounds_max[a] = origin[a] + static_cast<float>(mx[a]) * voxel;
  }
  t.metadata = "{\"generator\":\"svo tests/runtime/shapes\"}";
  return t;
}

namespace {
std::array<std::uint8_t, 3> pattern(float x, float y, float z) {
  auto ch = [](float v) { return static_cast<std::uint8_t>(std::lround(127.5f + 110.0f * v)); };
  return {ch(std::sin(5.0f * x + 1.0f)), ch(std::sin(6.0f * y + 2.0f * z)), ch(std::cos(4.0f * (x + z)))};
}
}  // namespace

namespace {
// True when the sphere of `radius` about the origin passes through the box [lo, hi]: the box's
// nearest point is inside it and its farthest outside.
bool crossesSphere(const std::array<float, 3>& lo, const std::array<float, 3>& hi, float radius) {
  float dmin = 0, dmax = 0;
  for (std::size_t a = 0; a < 3; ++a) {
    const float near = std::max(lo[a], std::min(0.0f, hi[a]));
    const float far = std::max(std::fabs(lo[a]), std::fabs(hi[a]));
    dmin += near * near;
    dmax += far * far;
  }
  return std::sqrt(dmin) <= radius && radius <= std::sqrt(dmax);
}
}  // namespace

format::Tree sphereShell(std::uint32_t resolution, float radius) {
  const float voxel = 2.0f / static_cast<float>(resolution);
  return voxelize(resolution, {-1, -1, -1}, voxel, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    LeafSample s;
    if (!crossesSphere(lo, hi, radius)) return s;
    s.occupied = true;
    const float cx = 0.5f * (lo[0] + hi[0]), cy = 0.5f * (lo[1] + hi[1]), cz = 0.5f * (lo[2] + hi[2]);
    const float l = std::sqrt(cx * cx + cy * cy + cz * cz);
    s.normal = {cx / l, cy / l, cz / l};
    s.color = pattern(cx, cy, cz);
    return s;
  });
}

format::Tree plainShell(std::uint32_t resolution, float openAbove, float normalSign,
                        std::array<std::uint8_t, 3> color, float radius) {
  const float voxel = 2.0f / static_cast<float>(resolution);
  return voxelize(resolution, {-1, -1, -1}, voxel, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    LeafSample s;
    if (!crossesSphere(lo, hi, radius)) return s;
    const float cx = 0.5f * (lo[0] + hi[0]), cy = 0.5f * (lo[1] + hi[1]), cz = 0.5f * (lo[2] + hi[2]);
    if (cz > openAbove) return s;
    s.occupied = true;
    const float l = std::sqrt(cx * cx + cy * cy + cz * cz);
    s.normal = {normalSign * cx / l, normalSign * cy / l, normalSign * cz / l};
    s.color = color;
    return s;
  });
}

format::Tree heightfield(std::uint32_t resolution) {
  const float voxel = 2.0f / static_cast<float>(resolution);
  auto h = [](float x, float y) {
    return 0.12f * std::sin(3.1f * x + 0.4f) * std::cos(2.3f * y) + 0.05f * std::sin(9.0f * x + 7.0f * y) - 0.3f;
  };
  return voxelize(resolution, {-1, -1, -1}, voxel, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    LeafSample s;
    // h's range over the footprint from a 3 x 3 grid of samples, widened by the largest change
    // between samples (|grad h| < 1.1 here, half a cell apart).
    float hmin = 1e9f, hmax = -1e9f;
    for (int j = 0; j <= 2; ++j)
      for (int i = 0; i <= 2; ++i) {
        const float v = h(lo[0] + 0.5f * static_cast<float>(i) * voxel, lo[1] + 0.5f * static_cast<float>(j) * voxel);
        hmin = std::min(hmin, v);
        hmax = std::max(hmax, v);
      }
    const float pad = 0.6f * voxel;
    if (hi[2] < hmin - pad || lo[2] > hmax + pad) return s;
    s.occupied = true;
    const float cx = 0.5f * (lo[0] + hi[0]), cy = 0.5f * (lo[1] + hi[1]), e = 1e-3f;
    const float gx = (h(cx + e, cy) - h(cx - e, cy)) / (2 * e), gy = (h(cx, cy + e) - h(cx, cy - e)) / (2 * e);
    const float l = std::sqrt(gx * gx + gy * gy + 1.0f);
    s.normal = {-gx / l, -gy / l, 1.0f / l};
    s.color = pattern(cx, cy, 0.5f * (lo[2] + hi[2]));
    return s;
  });
}

format::Tree solidBox(std::uint32_t resolution, const std::array<float, 3>& half) {
  const float voxel = 2.0f / static_cast<float>(resolution);
  return voxelize(resolution, {-1, -1, -1}, voxel, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    LeafSample s;
    float c[3];
    for (std::size_t a = 0; a < 3; ++a) {
      c[a] = 0.5f * (lo[a] + hi[a]);
      if (std::fabs(c[a]) > half[a]) return s;
    }
    s.occupied = true;
    // Normal of the nearest face.
    std::size_t best = 0;
    float bestGap = 1e9f;
    for (std::size_t a = 0; a < 3; ++a) {
      const float gap = half[a] - std::fabs(c[a]);
      if (gap < bestGap) {
        bestGap = gap;
        best = a;
      }
    }
    s.normal = {0, 0, 0};
    s.normal[best] = c[best] >= 0 ? 1.0f : -1.0f;
    s.color = pattern(c[0], c[1], c[2]);
    return s;
  });
}

format::Tree tiltedPlate(std::uint32_t resolution) {
  const float voxel = 2.0f / static_cast<float>(resolution);
  // Plane through the origin with normal n; keep cells the plane crosses, inside an ellipse
  // with an off-centre hole.
  const float n[3] = {0.35f, -0.25f, 0.9028f};
  const float nl = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  return voxelize(resolution, {-1, -1, -1}, voxel, [&](const std::array<float, 3>& lo, const std::array<float, 3>& hi) {
    LeafSample s;
    float dmin = 0, dmax = 0;
    for (std::size_t a = 0; a < 3; ++a) {
      const float u = n[a] / nl;
      dmin += std::min(u * lo[a], u * hi[a]);
      dmax += std::max(u * lo[a], u * hi[a]);
    }
    if (!(dmin <= 0.0f && 0.0f <= dmax)) return s;
    const float cx = 0.5f * (lo[0] + hi[0]), cy = 0.5f * (lo[1] + hi[1]), cz = 0.5f * (lo[2] + hi[2]);
    const float e = (cx * cx) / 0.64f + (cy * cy) / 0.36f;
    if (e > 1.0f) return s;
    const float hx = cx - 0.25f, hy = cy + 0.1f;
    if (hx * hx + hy * hy < 0.03f) return s;
    s.occupied = true;
    s.normal = {n[0] / nl, n[1] / nl, n[2] / nl};
    s.color = pattern(cx, cy, cz);
    return s;
  });
}

runtime::SvoObject toObject(const format::Tree& tree, const std::string& name, format::FadeLayout layout) {
  std::vector<std::uint8_t> bytes;
  runtime::SvoObject obj;
  const format::Error e = format::serialize(tree, &bytes, layout);
  EXPECT_FALSE(e) << e.message;
  if (e) return obj;
  const svo::runtime::Error p = runtime::SvoObject::fromBytes(std::move(bytes), &obj, true, name);
  EXPECT_FALSE(p) << p.message;
  return obj;
}

format::Tree treeOf(const format::View& view) {
  const format::FileHeader& h = view.header();
  format::Tree t;
  t.resolution = h.resolution;
  t.flags = h.flags;
  for (int a = 0; a < 3; ++a) {
    t.bounds_min[a] = h.bounds_min[a];
    t.bounds_max[a] = h.bounds_max[a];
    t.grid_origin[a] = h.grid_origin[a];
  }
  t.voxel_size = h.voxel_size;
  t.metadata = std::string(view.metadata());
  t.levels.resize(view.levelCount());
  for (std::uint32_t l = 0; l < view.levelCount(); ++l) {
    const format::LevelView& lv = view.level(l);
    format::LevelData& d = t.levels[l];
    const std::uint64_t n = lv.node_count;
    d.colors.assign(lv.colors, lv.colors + 3 * n);
    for (std::uint64_t i = 0; i < n; ++i) d.normals.push_back(lv.normal(i));
    if (lv.slabs) d.slabs.assign(lv.slabs, lv.slabs + n);
    if (l + 1 == view.levelCount()) continue;
    d.masks.assign(lv.masks, lv.masks + n);
    for (std::uint64_t i = 0; lv.fade && i < n; ++i)
      for (unsigned s = 0; s < 8; ++s)
        if (!(lv.mask(i) & (1u << s))) d.fade.push_back(lv.fadeIndex(i, s));
  }
  return t;
}

namespace {
// Every node's integer cell coordinates, level by level (children follow their parents' order,
// in slot order: the format's node order).
std::vector<std::vector<std::array<std::uint32_t, 3>>> nodeCells(const format::Tree& t) {
  std::vector<std::vector<std::array<std::uint32_t, 3>>> cells(t.levels.size());
  cells[0].push_back({0, 0, 0});
  for (std::size_t l = 0; l + 1 < t.levels.size(); ++l)
    for (std::size_t i = 0; i < t.levels[l].nodeCount(); ++i)
      for (unsigned slot = 0; slot < 8; ++slot)
        if ((t.levels[l].masks[i] >> slot) & 1u) {
          const auto& p = cells[l][i];
          cells[l + 1].push_back({2 * p[0] + (slot & 1u), 2 * p[1] + ((slot >> 1) & 1u), 2 * p[2] + ((slot >> 2) & 1u)});
        }
  return cells;
}

}  // namespace

void addSlabs(format::Tree* t, const Surface& surf) {
  const auto cells = nodeCells(*t);
  const std::uint32_t finest = static_cast<std::uint32_t>(t->levels.size()) - 1;
  for (std::uint32_t l = 0; l <= finest; ++l) {
    format::LevelData& lv = t->levels[l];
    lv.slabs.assign(lv.nodeCount(), format::kSlabFull);
    const double s = std::ldexp(static_cast<double>(t->voxel_size), static_cast<int>(finest - l));
    for (std::size_t i = 0; i < lv.nodeCount(); ++i) {
      const auto nn = format::decodeNormalOct16(lv.normals[i]);
      const glm::dvec3 n(nn[0], nn[1], nn[2]);
      glm::dvec3 lo;
      for (int a = 0; a < 3; ++a) lo[a] = t->grid_origin[a] + cells[l][i][a] * s;
      const glm::dvec3 c = lo + glm::dvec3(0.5 * s);
      double dmin = std::numeric_limits<double>::infinity(), dmax = -dmin;
      constexpr int K = 8;
      for (int z = 0; z < K; ++z)
        for (int y = 0; y < K; ++y)
          for (int x = 0; x < K; ++x) {
            const glm::dvec3 p = surf.closest(lo + glm::dvec3(x + 0.5, y + 0.5, z + 0.5) * (s / K));
            bool in = true;
            for (int a = 0; a < 3; ++a) in = in && p[a] >= lo[a] - 1e-9 && p[a] <= lo[a] + s + 1e-9;
            if (!in) continue;
            const double d = glm::dot(p - c, n) / s;
            dmin = std::min(dmin, d);
            dmax = std::max(dmax, d);
          }
      for (int axis = 0; axis < 3; ++axis)
        for (int e = 0; e < 4; ++e) {
          glm::dvec3 a = lo;
          a[(axis + 1) % 3] += (e & 1) ? s : 0.0;
          a[(axis + 2) % 3] += (e & 2) ? s : 0.0;
          constexpr int kSteps = 16;
          for (int k = 0; k < kSteps; ++k) {
            glm::dvec3 p0 = a, p1 = a;
            p0[axis] += s * k / kSteps;
            p1[axis] += s * (k + 1) / kSteps;
            if ((surf.side(p0) < 0) == (surf.side(p1) < 0)) continue;
            for (int it = 0; it < 40; ++it) {
              const glm::dvec3 m = 0.5 * (p0 + p1);
              ((surf.side(m) < 0) == (surf.side(p0) < 0) ? p0 : p1) = m;
            }
            const double d = glm::dot(0.5 * (p0 + p1) - c, n) / s;
            dmin = std::min(dmin, d);
            dmax = std::max(dmax, d);
          }
        }
      lv.slabs[i] = format::encodeSlab(dmin, dmax);
    }
  }
}


}  // namespace svo::test
