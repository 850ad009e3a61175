// The tile beam of the CPU tracers (cpu_trace.h): a pixel rectangle's frustum walked through the
// octree once, giving every ray of the rectangle a range of t that holds its first hit.
#include "cpu_trace.h"

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <glm/matrix.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>

namespace svo::runtime::detail {

namespace {

// Set bits of a byte (the beam runs where the POPCNT instruction may be missing).
constexpr std::array<std::uint8_t, 256> makePop8() {
  std::array<std::uint8_t, 256> t{};
  for (unsigned i = 0; i < 256; ++i) t[i] = static_cast<std::uint8_t>((i & 1u) + ((i >> 1) & 1u) + ((i >> 2) & 1u) +
                                                                      ((i >> 3) & 1u) + ((i >> 4) & 1u) + ((i >> 5) & 1u) +
                                                                      ((i >> 6) & 1u) + ((i >> 7) & 1u));
  return t;
}
constexpr std::array<std::uint8_t, 256> kPop8 = makePop8();

}  // namespace

bool tileFrustum(const CameraBasis& basis, std::uint32_t x0, std::uint32_t y0, std::uint32_t x1, std::uint32_t y1,
                 TileFrustum* out) {
  // p - eye = M (u, v, t) with M = [right up forward]; rows of M^-1 give u, v and t.
  const glm::mat3 M(basis.right, basis.up, basis.forward);
  const float det = glm::determinant(M);
  if (!std::isfinite(det) || std::fabs(det) < 1e-30f) return false;
  const glm::mat3 R = glm::transpose(glm::inverse(M));  // columns of R = rows of M^-1
  const glm::vec3 ru = R[0], rv = R[1], rt = R[2];
  // Pixel centres x0 - 1 .. x1 (one pixel beyond the rectangle on each side); y grows down, so
  // the view-plane v range is [viewY(y1), viewY(y0 - 1)].
  const glm::vec2 lo = basis.viewPlane(static_cast<float>(x0) - 1.0f, static_cast<float>(y1));
  const glm::vec2 hi = basis.viewPlane(static_cast<float>(x1), static_cast<float>(y0) - 1.0f);
  const float ua = lo.x, ub = hi.x, va = lo.y, vb = hi.y;
  TileFrustum& f = *out;
  f.eye = basis.eye;
  f.g = rt;
  {
    const glm::vec3 d = basis.orthographic() ? basis.forward
                                              : basis.forward + 0.5f * (ua + ub) * basis.right + 0.5f * (va + vb) * basis.up;
    f.mirror = (d.x < 0.0f ? 1u : 0u) | (d.y < 0.0f ? 2u : 0u) | (d.z < 0.0f ? 4u : 0u);
  }
  if (basis.orthographic()) {
    // u in [ua, ub] and v in [va, vb] directly.
    f.n[0] = ru;
    f.w[0] = -ua;
    f.n[1] = -ru;
    f.w[1] = ub;
    f.n[2] = rv;
    f.w[2] = -va;
    f.n[3] = -rv;
    f.w[3] = vb;
  } else {
    // u / t in [ua, ub]: u - ua t >= 0 and ub t - u >= 0 for t > 0 (points behind the eye are
    // never hit; a box is culled only when all of it is outside one plane, so they do no harm).
    f.n[0] = ru - ua * rt;
    f.n[1] = ub * rt - ru;
    f.n[2] = rv - va * rt;
    f.n[3] = vb * rt - rv;
    for (float& w : f.w) w = 0.0f;
  }
  return true;
}

BeamRange beamRange(const Context& cx, const TileFrustum& f, std::uint64_t* nodes) {
  BeamRange r;
  const format::View& view = cx.object->view();
  const std::uint32_t target = cx.lod.drawn_level == 0 ? 0 : cx.lod.drawn_level - 1;
  const glm::vec3 gmin = cx.gridMin, extent = cx.gridMax - cx.gridMin;
  const float* wr = f.w;
  const glm::vec3 an[4] = {glm::abs(f.n[0]), glm::abs(f.n[1]), glm::abs(f.n[2]), glm::abs(f.n[3])};
  const glm::vec3 ag = glm::abs(f.g);
  // The tracer's t of a box face carries rounding of a few ulps of the coordinates and of t per
  // level (the midpoints); the margin is far larger: 1e-4 of the grid's extent along g plus 1e-4
  // of |t|.
  const float tPad = 1e-4f * glm::dot(ag, extent);
  struct Item {
    std::uint64_t index;
    std::uint32_t level, x, y, z;
  };
  Item stack[8 * format::kMaxLevels + 8];
  int depth = 0;
  stack[depth++] = Item{0, 0, 0, 0, 0};
  std::uint64_t tested = 0;
  while (depth > 0) {
    const Item it = stack[--depth];
    const float cell = 1.0f / static_cast<float>(std::uint64_t{1} << it.level);
    const glm::vec3 h = 0.5f * cell * extent;
    const glm::vec3 c = gmin + (glm::vec3(static_cast<float>(it.x), static_cast<float>(it.y), static_cast<float>(it.z)) +
                                0.5f) * cell * extent - f.eye;
    ++tested;
    bool outside = false;
    for (int i = 0; i < 4 && !outside; ++i) {
      const float sd = glm::dot(f.n[i], c) + glm::dot(an[i], h) + wr[i];
      const float pad = 1e-5f * (glm::dot(an[i], glm::abs(c) + h) + std::fabs(wr[i]));
      outside = sd < -pad;
    }
    if (outside) continue;
    const float tc = glm::dot(f.g, c), th = glm::dot(ag, h);
    const float lo = tc - th;
    const float pad = tPad + 1e-4f * std::max(std::fabs(lo), std::fabs(tc + th));
    // A box that cannot lower the range's low end, nor can anything inside it (t ranges within
    // this one's, pads no larger; twice the pad covers their own rounding), is not walked.
    if (r.any && lo - 2.0f * pad >= r.lo) continue;
    const bool leaf = cx.node != nullptr ? nodeDrawn(*cx.node, it.level, it.x, it.y, it.z) : it.level == target;
    if (leaf) {
      r.lo = r.any ? std::min(r.lo, lo - pad) : lo - pad;
      r.any = true;
      continue;
    }
    const format::LevelView& lv = view.level(it.level);
    const unsigned mask = lv.mask(it.index);
    if (mask == 0) continue;
    const std::uint64_t first = lv.childIndex(it.index, static_cast<unsigned>(__builtin_ctz(mask)));
    // Children pushed far to near (the octant order of the frustum's mean direction), so the
    // nearest is walked first and the low end is found early.
    for (int k = 7; k >= 0; --k) {
      const unsigned slot = static_cast<unsigned>(k) ^ f.mirror;
      if (!((mask >> slot) & 1u)) continue;
      const std::uint64_t child = first + kPop8[mask & ((1u << slot) - 1u)];
      stack[depth++] = Item{child, it.level + 1, 2 * it.x + (slot & 1u), 2 * it.y + ((slot >> 1) & 1u),
                            2 * it.z + ((slot >> 2) & 1u)};
    }
  }
  *nodes += tested;
  // The high end is not tracked: bounding it needs the far boxes too, which cost more beam work
  // than the rays it would stop early saved (measured, docs/BENCHMARKS.md).
  r.hi = std::numeric_limits<float>::infinity();
  return r;
}

bool tileStartNode(const Context& cx, const CameraBasis& basis, std::uint32_t x0, std::uint32_t y0, std::uint32_t x1,
                   std::uint32_t y1, float lo, StartNode* out) {
  if (cx.lod.drawn_level < 2 || x1 <= x0 || y1 <= y0 || !std::isfinite(lo)) return false;
  const format::View& view = cx.object->view();
  // The deepest level a start node may have: object granularity, the one whose children are
  // drawn; node granularity, the one above the finest (nodes deeper are never descended).
  const std::uint32_t levels = cx.object->levelCount();
  const std::uint32_t deepest = cx.node != nullptr ? levels - 2 : cx.lod.drawn_level - 1;
  // The frustum's corner rays (pixel centres: every ray of the block lies between them).
  const std::uint32_t px[4] = {x0, x1 - 1, x0, x1 - 1}, py[4] = {y0, y0, y1 - 1, y1 - 1};
  glm::vec3 ro[4], rd[4];
  for (int c = 0; c < 4; ++c) {
    ro[c] = basis.rayOrigin(px[c], py[c]);
    rd[c] = basis.rayDirection(px[c], py[c]);
  }
  const glm::vec3 extent = cx.gridMax - cx.gridMin;
  // The section of the frustum between lo and lo + e / 2 (e a cell edge of the level tried), as
  // the box of its eight corners, in the grid's unit cube; from the deepest level up, the first
  // whose cell holds it. A longer section fits only coarser nodes, a shorter one sends more rays
  // round again; on the terrain walk at 1024^3, 0, 1/4, 1/2 and 1 edge tested 27.9, 27.8, 28.7
  // and 31.7 cells per ray (the second walks counted) with no measurable difference in time.
  std::uint32_t level = 0;
  glm::uvec3 cell(0u);
  for (std::uint32_t l = deepest; l >= 1; --l) {
    const float e = glm::max(glm::max(extent.x, extent.y), extent.z) / static_cast<float>(std::uint64_t{1} << l);
    glm::vec3 mn(std::numeric_limits<float>::infinity()), mx(-std::numeric_limits<float>::infinity());
    for (int c = 0; c < 4; ++c)
      for (const float t : {lo, lo + 0.5f * e}) {
        const glm::vec3 p = (ro[c] + t * rd[c] - cx.gridMin) / extent;
        mn = glm::min(mn, p);
        mx = glm::max(mx, p);
      }
    if (!(mn.x >= 0.0f && mn.y >= 0.0f && mn.z >= 0.0f && mx.x < 1.0f && mx.y < 1.0f && mx.z < 1.0f)) break;
    const float k = static_cast<float>(std::uint64_t{1} << l);
    const glm::uvec3 a(mn * k), b(mx * k);
    if (a == b) {
      level = l;
      cell = a;
      break;
    }
  }
  if (level == 0) return false;
  // Down from the root along the cell's path while the nodes exist and are descended.
  StartNode sn;
  std::uint64_t index = 0;
  for (std::uint32_t l = 0; l < level; ++l) {
    const std::uint32_t sh = level - 1 - l;
    const unsigned slot = ((cell.x >> sh) & 1u) | (((cell.y >> sh) & 1u) << 1) | (((cell.z >> sh) & 1u) << 2);
    const std::uint32_t x = cell.x >> sh >> 1, y = cell.y >> sh >> 1, z = cell.z >> sh >> 1;
    if (cx.node != nullptr && nodeDrawState(*cx.node, l, x, y, z).drawn) break;  // draws its children
    const format::LevelView& lv = view.level(l);
    if (!((lv.mask(index) >> slot) & 1u)) break;  // no such child: start at its parent
    index = lv.childIndex(index, slot);
    sn.level = l + 1;
    sn.index = index;
    sn.x = cell.x >> sh;
    sn.y = cell.y >> sh;
    sn.z = cell.z >> sh;
  }
  if (sn.level == 0) return false;
  if (cx.node != nullptr) sn.draw = nodeDrawState(*cx.node, sn.level, sn.x, sn.y, sn.z);
  *out = sn;
  return true;
}

}  // namespace svo::runtime::detail
