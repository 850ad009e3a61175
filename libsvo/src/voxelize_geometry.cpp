// Exact geometric predicates of the voxelizer (double precision) and colour conversions.
#include <algorithm>
#include <cmath>

#include "svo/bake/voxelize.h"

namespace svo::bake::geom {
namespace {

inline Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vec3d add(const Vec3d& a, const Vec3d& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vec3d scale(const Vec3d& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline double dot(const Vec3d& a, const Vec3d& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline Vec3d cross(const Vec3d& a, const Vec3d& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// Projections of the three vertices on `axis` against the box's projection radius.
inline bool separated(const Vec3d& axis, const Vec3d& v0, const Vec3d& v1, const Vec3d& v2,
                      double half) {
  const double p0 = dot(axis, v0), p1 = dot(axis, v1), p2 = dot(axis, v2);
  const double r = half * (std::fabs(axis[0]) + std::fabs(axis[1]) + std::fabs(axis[2]));
  const double mn = std::min(p0, std::min(p1, p2));
  const double mx = std::max(p0, std::max(p1, p2));
  return mn > r || mx < -r;
}

}  // namespace

bool triangleBoxOverlap(const Vec3d& boxCenter, double half, const Vec3d& a, const Vec3d& b,
                        const Vec3d& c) {
  const Vec3d v0 = sub(a, boxCenter), v1 = sub(b, boxCenter), v2 = sub(c, boxCenter);
  // Box face normals.
  for (int k = 0; k < 3; ++k) {
    const double mn = std::min(v0[k], std::min(v1[k], v2[k]));
    const double mx = std::max(v0[k], std::max(v1[k], v2[k]));
    if (mn > half || mx < -half) return false;
  }
  const Vec3d e0 = sub(v1, v0), e1 = sub(v2, v1), e2 = sub(v0, v2);
  // Triangle normal.
  const Vec3d n = cross(e0, e1);
  {
    const double d = dot(n, v0);
    const double r = half * (std::fabs(n[0]) + std::fabs(n[1]) + std::fabs(n[2]));
    if (d > r || d < -r) return false;
  }
  // Edge x box-axis cross products.
  const Vec3d edges[3] = {e0, e1, e2};
  for (const Vec3d& e : edges) {
    const Vec3d axes[3] = {{0, -e[2], e[1]}, {e[2], 0, -e[0]}, {-e[1], e[0], 0}};
    for (const Vec3d& ax : axes) {
      if (ax[0] == 0 && ax[1] == 0 && ax[2] == 0) continue;
      if (separated(ax, v0, v1, v2, half)) return false;
    }
  }
  return true;
}

Vec3d closestPointOnTriangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c,
                             Vec3d* bary) {
  // Ericson, Real-Time Collision Detection, 5.1.5.
  const Vec3d ab = sub(b, a), ac = sub(c, a), ap = sub(p, a);
  const double d1 = dot(ab, ap), d2 = dot(ac, ap);
  if (d1 <= 0 && d2 <= 0) { *bary = {1, 0, 0}; return a; }
  const Vec3d bp = sub(p, b);
  const double d3 = dot(ab, bp), d4 = dot(ac, bp);
  if (d3 >= 0 && d4 <= d3) { *bary = {0, 1, 0}; return b; }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    *bary = {1 - v, v, 0};
    return add(a, scale(ab, v));
  }
  const Vec3d cp = sub(p, c);
  const double d5 = dot(ab, cp), d6 = dot(ac, cp);
  if (d6 >= 0 && d5 <= d6) { *bary = {0, 0, 1}; return c; }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    *bary = {1 - w, 0, w};
    return add(a, scale(ac, w));
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *bary = {0, 1 - w, w};
    return add(b, scale(sub(c, b), w));
  }
  const double denom = va + vb + vc;
  if (!(denom > 0)) {  // degenerate triangle: fall back to vertex a
    *bary = {1, 0, 0};
    return a;
  }
  const double v = vb / denom, w = vc / denom;
  *bary = {1 - v - w, v, w};
  return add(a, add(scale(ab, v), scale(ac, w)));
}

namespace {
inline std::uint64_t spread3(std::uint32_t v) {
  std::uint64_t x = v & 0xFFFFu;
  x = (x | (x << 16)) & 0x0000FF0000FFull;
  x = (x | (x << 8)) & 0x00F00F00F00F00Full;
  x = (x | (x << 4)) & 0x0C30C30C30C30C3ull;
  x = (x | (x << 2)) & 0x249249249249249ull;
  return x;
}
inline std::uint32_t compact3(std::uint64_t x) {
  x &= 0x249249249249249ull;
  x = (x | (x >> 2)) & 0x0C30C30C30C30C3ull;
  x = (x | (x >> 4)) & 0x00F00F00F00F00Full;
  x = (x | (x >> 8)) & 0x0000FF0000FFull;
  x = (x | (x >> 16)) & 0xFFFFull;
  return static_cast<std::uint32_t>(x);
}
}  // namespace

bool triangleCellRange(const Vec3d& a, const Vec3d& b, const Vec3d& c, double cellSize, std::int64_t cells,
                       std::int64_t lo[3], std::int64_t hi[3]) {
  for (int k = 0; k < 3; ++k) {
    const double mn = std::min(a[k], std::min(b[k], c[k])) - kOverlapEpsilon;
    const double mx = std::max(a[k], std::max(b[k], c[k])) + kOverlapEpsilon;
    const double cl = std::max(0.0, std::ceil(mn / cellSize) - 1.0);
    const double ch = std::min(static_cast<double>(cells - 1), std::floor(mx / cellSize));
    if (cl > ch) return false;
    lo[k] = static_cast<std::int64_t>(cl);
    hi[k] = static_cast<std::int64_t>(ch);
  }
  return true;
}

std::uint64_t mortonEncode(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  return spread3(x) | (spread3(y) << 1) | (spread3(z) << 2);
}
void mortonDecode(std::uint64_t code, std::uint32_t* x, std::uint32_t* y, std::uint32_t* z) {
  *x = compact3(code);
  *y = compact3(code >> 1);
  *z = compact3(code >> 2);
}

float srgbToLinear(std::uint8_t v) {
  static const auto table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) {
      const double c = i / 255.0;
      t[static_cast<std::size_t>(i)] =
          static_cast<float>(c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4));
    }
    return t;
  }();
  return table[v];
}

std::uint8_t linearToSrgb8(float v) {
  // Rounds in sRGB space: the result is the number of thresholds decode((k + 0.5) / 255),
  // k = 0..254, that v reaches (a table search instead of a pow per channel).
  static const auto thresholds = [] {
    std::array<float, 255> t{};
    for (int k = 0; k < 255; ++k) {
      const double s = (k + 0.5) / 255.0;
      t[static_cast<std::size_t>(k)] =
          static_cast<float>(s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4));
    }
    return t;
  }();
  if (!(v > 0.0f)) return 0;  // also NaN
  return static_cast<std::uint8_t>(std::upper_bound(thresholds.begin(), thresholds.end(), v) -
                                   thresholds.begin());
}

}  // namespace svo::bake::geom
