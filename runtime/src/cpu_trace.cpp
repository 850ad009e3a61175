// The CPU ray tracer's core: parametric front-to-back octree traversal down to the drawn level
// and the paper/center/discrete transitions (cpu_trace.h).
#include "cpu_trace.h"

#include "svo/format/slab.h"

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__)
#include <immintrin.h>
#endif

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "the CPU tracer reads the .svo mask words in place and needs a little-endian host"
#endif

namespace svo::runtime::detail {

namespace {
// decodeNormalOct16's first step for one byte: min(b, 254) / 254 * 2 - 1 (constant-folded with
// the same IEEE single operations, so the same floats; the test compares every code).
constexpr std::array<float, 256> octAxisTable() {
  std::array<float, 256> t{};
  for (unsigned b = 0; b < 256; ++b) t[b] = static_cast<float>(b < 254u ? b : 254u) / 254.0f * 2.0f - 1.0f;
  return t;
}
constexpr std::array<float, 256> kOctAxis = octAxisTable();
// format::decodeNormalOct16 with its two divisions by 254 read from kOctAxis, then the format's
// own fold (decodeNormal, cpu_trace.h).
inline glm::vec3 octDecode(std::uint16_t packed) {
  const std::array<float, 3> n = format::unfoldNormalOct(kOctAxis[packed & 0xFFu], kOctAxis[packed >> 8]);
  return glm::vec3(n[0], n[1], n[2]);
}
}  // namespace

glm::vec3 decodeNormal(std::uint16_t packed) { return octDecode(packed); }

namespace {

// std::max / std::min by value (same comparisons, so the same results): taking the address of
// the operands kept them in memory in the hot loop.
inline float vmax(float a, float b) { return a < b ? b : a; }
inline float vmin(float a, float b) { return b < a ? b : a; }

inline glm::vec3 colorAt(const format::LevelView& lv, std::uint64_t i) {
  const std::uint8_t* c = lv.colors + 3 * i;
  return glm::vec3(static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2])) *
         (1.0f / 255.0f);
}
// Table: octDecode (the slab tracers, which decode a normal for every drawn box they test: its
// planes are oriented by it); else the format's own decode, which the cube tracers, decoding
// only the normals of boxes hit, ran faster with (Wuson 256^3, discrete 7 as cubes, 1 thread:
// 0.54 ms against 0.57 with the table). The same floats either way.
template <bool Table>
inline glm::vec3 normalAt(const format::LevelView& lv, std::uint64_t i) {
  if constexpr (Table) {
    return octDecode(lv.normal(i));
  } else {
    const auto n = format::decodeNormalOct16(lv.normal(i));
    return glm::vec3(n[0], n[1], n[2]);
  }
}
// Renormalises; a zero vector (opposite normals half-way) falls back to `fallback`.
inline glm::vec3 normalizeOr(const glm::vec3& v, const glm::vec3& fallback) {
  const float l2 = glm::dot(v, v);
  if (!(l2 > 1e-20f)) return fallback;
  return v / std::sqrt(l2);
}

// The format's child lookup (rank of the 8-node block + popcount of the masks before the node),
// inlined here. The portable build has no POPCNT instruction and the library call dominated the
// descent, so the tracer is compiled twice (traceImpl<Hw>): with the instruction, picked at run
// time where the CPU has it, and with a branch-free software popcount. Both give the same
// integers. Same contract as format::LevelView::childIndex.
inline unsigned popcount64(std::uint64_t x) {
  x = x - ((x >> 1) & 0x5555555555555555ull);
  x = (x & 0x3333333333333333ull) + ((x >> 2) & 0x3333333333333333ull);
  x = (x + (x >> 4)) & 0x0F0F0F0F0F0F0F0Full;
  return static_cast<unsigned>((x * 0x0101010101010101ull) >> 56);
}
template <bool Hw>
inline unsigned popcountT(std::uint64_t x) {
  if constexpr (Hw) return static_cast<unsigned>(__builtin_popcountll(x));
  else return popcount64(x);
}
template <bool Hw>
inline std::uint64_t childIndexOf(const format::LevelView& lv, std::uint64_t i, unsigned slot) {
  const std::uint64_t block = i / format::kRankBlock;
  const unsigned within = static_cast<unsigned>(i % format::kRankBlock);
  const std::uint8_t* r = lv.ranks + 4 * block;
  std::uint64_t rank = static_cast<std::uint64_t>(r[0]) | (static_cast<std::uint64_t>(r[1]) << 8) |
                       (static_cast<std::uint64_t>(r[2]) << 16) | (static_cast<std::uint64_t>(r[3]) << 24);
  std::uint64_t word;
  std::memcpy(&word, lv.masks + format::kRankBlock * block, sizeof word);  // little-endian host
  // The masks of the nodes before this one in the block, and this node's slots below `slot`.
  const std::uint64_t below = (std::uint64_t{1} << (8 * within + slot)) - 1;
  rank += popcountT<Hw>(word & below);
  return rank;
}

// The light factor of a stored normal `n` (renormalised; `fallback` when it is zero) for the
// object-space ray direction `d`. A transformed instance (Context::worldNormals) applies the
// two-sided rule in object space (n . d keeps its sign under the pair M^-T, M), then takes the
// normal to world space, where the light is; the rule does not flip it again (n' . -n' < 0).
inline float shadeFactor(const Context& cx, const glm::vec3& n, const glm::vec3& fallback, const glm::vec3& d) {
  if (!cx.worldNormals) return cx.shader->light(normalizeOr(n, fallback), d);
  const glm::vec3 m = cx.shader->twoSided() ? faceViewer(n, d) : n;
  const glm::vec3 w = normalizeOr(cx.normalMatrix * m, glm::vec3(0.0f, 0.0f, 1.0f));
  return cx.shader->light(w, -w);
}

// ---- Voxel shape: slabs (renderer.h VoxelShape; docs/RUNTIME.md "Voxel shape: slabs") ----
// A node's two planes in the grid frame (points x measured from gridMin): lo <= dot(n, x) <= hi.
// One fixed frame for every level, so that the parent's planes come out bit for bit the same
// whether the parent is drawn or its children are at w = 0. `full`: the whole-cube byte (the
// pair at +-sqrt(3)/2 s about the centre, which holds the whole cell).
struct SlabPlanes {
  glm::vec3 n;
  float lo, hi;
  bool full;
};
inline SlabPlanes slabPlanes(const Context& cx, const format::LevelView& lv, std::uint32_t level, std::uint64_t i,
                             std::uint32_t x, std::uint32_t y, std::uint32_t z, const glm::vec3& n) {
  const format::Slab sl = format::decodeSlab(lv.slabs[i]);
  const float s = cx.cellEdge[level];
  const glm::vec3 c((static_cast<float>(x) + 0.5f) * s, (static_cast<float>(y) + 0.5f) * s,
                    (static_cast<float>(z) + 0.5f) * s);
  const float m = glm::dot(n, c);
  return SlabPlanes{n, m + s * (sl.offset - sl.half), m + s * (sl.offset + sl.half), sl.full};
}
// Narrows [*be, *bx] to the ray parameters where og + t d (og: the ray's origin from gridMin)
// lies between the planes lo <= dot(n, x) <= hi; false when the ray runs parallel to them
// outside (n = 0, two opposite normals blended half-way: the whole cell or nothing).
// Both plane parameters are computed and the pair picked by the sign of a (selects, not a branch
// per sign, which the drawn boxes' mixed orientations mispredict): the same floats.
inline bool clipSlab(const glm::vec3& n, float lo, float hi, const glm::vec3& og, const glm::vec3& d, float* be,
                     float* bx) {
  const float a = glm::dot(n, d), q = glm::dot(n, og);
  const bool pos = a > 0.0f;
  if (!pos && !(a < 0.0f)) return q >= lo && q <= hi;
  const float tl = (lo - q) / a, th = (hi - q) / a;
  *be = vmax(*be, pos ? tl : th);
  *bx = vmin(*bx, pos ? th : tl);
  return true;
}
// A redundant box's fractions of its cell (fr, per axis lo/hi, unmirrored) moved into the
// extent that its parent's slab (p) takes in the cell along every axis the slab lies across
// (|n_a| > kSlabAcrossAxis: a sheet parallel to a cell face). There the shrinking box's moving
// face would otherwise cross the whole sheet at one w and the sheet would vanish at once (the
// box at 32^3 lost 594 pixels in one step of 16: C 3.32); inside the sheet's own extent the face
// cuts it down evenly. A slab that is tilted against every axis is cut progressively by the
// cell's moving faces already and keeps the cell's fractions (tightening those changed C by
// -0.1 to +0.1 on the test shapes and meshes). Writes `out` and returns false when the slab
// misses the cell (nothing to draw); `fr` must not be the whole cell (w = 0 stays exact).
constexpr float kSlabAcrossAxis = 0.98f;
inline bool fitToSlab(const SlabPlanes& p, float cellEdge, const glm::vec3& cellMin, const float fr[6], float out[6]) {
  // The slab in the cell's unit coordinates u = (x - cellMin) / cellEdge: lu <= dot(n, u) <= hu.
  const float ncl = glm::dot(p.n, cellMin);
  const float lu = (p.lo - ncl) / cellEdge, hu = (p.hi - ncl) / cellEdge;
  for (int a = 0; a < 3; ++a) {
    float g0 = 0.0f, g1 = 1.0f;
    const float na = p.n[a];
    if (std::fabs(na) > kSlabAcrossAxis) {
      // dot(n, u) - n_a u_a over the cell's other two axes spans [mn, mx].
      float mn = 0.0f, mx = 0.0f;
      for (int b = 0; b < 3; ++b)
        if (b != a) (p.n[b] < 0.0f ? mn : mx) += p.n[b];
      g0 = vmax(0.0f, na > 0.0f ? (lu - mx) / na : (hu - mn) / na);
      g1 = vmin(1.0f, na > 0.0f ? (hu - mn) / na : (lu - mx) / na);
      if (!(g0 <= g1)) return false;
    }
    out[2 * a] = g0 + (g1 - g0) * fr[2 * a];
    out[2 * a + 1] = g0 + (g1 - g0) * fr[2 * a + 1];
  }
  return true;
}

// A redundant box's parent slab (p) that lies across no axis (fitToSlab leaves its box as it
// is), thinned about its mid-plane by the box's scale k (its smallest extent, fr the fractions):
// the shrinking sheet stays joined to its neighbours' sheets, which thin about the same
// surface, instead of being cut only by the box's moving faces, which left a ramp of lost
// pixels toward w = 1 (baked C 1.36-1.71 -> 1.21-1.25, docs/BENCHMARKS.md "Slab transitions:
// approaches measured", row (0, 19)). A sheet across an axis is not thinned: fitToSlab already
// shrinks the box to it, and both together pop (box 32^3 C 2.02).
// `mid` and `half`: 0.5 (lo + hi) and 0.5 (hi - lo) of the unthinned planes (ParentAttr).
inline void thinSlab(SlabPlanes* p, float mid, float half, const float fr[6]) {
  float k = fr[1] - fr[0];
  for (int a = 1; a < 3; ++a) k = vmin(k, fr[2 * a + 1] - fr[2 * a]);
  const float h = half * k;
  p->lo = mid - h;
  p->hi = mid + h;
}

// One axis of a redundant box (renderer.h, ShrinkShape): `c` the fade direction's component,
// `high` whether the slot is the upper half of its parent along this axis. Along the fade
// direction the box keeps the face toward it; across it (c = 0) it keeps full extent
// (Across::Keep: AlongFade), the face toward the parent's centre (Across::Inner: Clustered), or
// shrinks about the cell centre (Across::Center: Uniform, Center, fade index 14).
enum class Across { Center, Inner, Keep };
void fractionsFor(float c, float s, Across across, bool high, float* lo, float* hi) {
  if (c > 0.5f) {
    *lo = 1.0f - s;
    *hi = 1.0f;
  } else if (c < -0.5f) {
    *lo = 0.0f;
    *hi = s;
  } else if (across == Across::Keep) {
    *lo = 0.0f;
    *hi = 1.0f;
  } else if (across == Across::Inner) {
    *lo = high ? 0.0f : 1.0f - s;
    *hi = high ? s : 1.0f;
  } else {
    *lo = 0.5f - 0.5f * s;
    *hi = 0.5f + 0.5f * s;
  }
}

// The rule across the fade direction `dir` for the options' transition and shape.
Across acrossFor(const float* dir, const RenderOptions& options) {
  const bool anyAxis = dir[0] != 0.0f || dir[1] != 0.0f || dir[2] != 0.0f;
  if (options.transition != Transition::Paper || !anyAxis) return Across::Center;
  if (options.shape == ShrinkShape::AlongFade) return Across::Keep;
  if (options.shape == ShrinkShape::Clustered) return Across::Inner;
  return Across::Center;
}

struct StackEntry {
  std::uint64_t index;
  float t0[3];
  float tm[3];
  float t1[3];
  unsigned next;  // mirrored index of the next child the ray pierces, 8 when none is left
  unsigned mask;  // child mask of the node
  std::uint32_t level;
  std::uint32_t x, y, z;  // node granularity: the node's cell coordinates and DrawState
  DrawState draw;
};

// Interpolates t at world fraction f of a cell whose mirrored entry/exit along this axis are
// (c0, c1); exact at f = 0 and f = 1.
inline float lerpT(float c0, float c1, float f) { return c0 * (1.0f - f) + c1 * f; }

// A stored normal's light factor for any ray (shadeFactor split in two): what does not depend
// on the ray is computed once per drawn box (`facing`), and `at` gives, per ray direction d,
// exactly what shadeFactor(cx, n, fallback, d) gives: the same operations on the same values.
// The ray enters only through the two-sided rule's sign, so a transformed instance's two world
// normals (for +n and -n; normalMatrix * -m is -(normalMatrix * m) bit for bit, but each is
// computed as shadeFactor would) are computed on first use.
struct Facing {
  glm::vec3 n{0.0f};  // without worldNormals: normalizeOr(n, fallback); with: the stored n
  float k[2] = {0.0f, 0.0f};  // worldNormals: the factor for n (0) and for -n (1)
  unsigned have = 0;          // worldNormals: bit s set when k[s] is computed
};
inline void facing(const Context& cx, const glm::vec3& n, const glm::vec3& fallback, Facing* f) {
  f->n = cx.worldNormals ? n : normalizeOr(n, fallback);
  f->have = 0;
}
inline float facingAt(const Context& cx, Facing* f, const glm::vec3& d) {
  if (!cx.worldNormals) return cx.shader->light(f->n, d);
  const glm::vec3& n = f->n;
  // faceViewer's test, written as it is there.
  const unsigned s = cx.shader->twoSided() && n.x * d.x + n.y * d.y + n.z * d.z > 0.0f ? 1u : 0u;
  if (!((f->have >> s) & 1u)) {
    const glm::vec3 m = s ? -n : n;
    const glm::vec3 w = normalizeOr(cx.normalMatrix * m, glm::vec3(0.0f, 0.0f, 1.0f));
    f->k[s] = cx.shader->light(w, -w);
    f->have |= 1u << s;
  }
  return f->k[s];
}

// The drawn level's two kinds of hit, shared by the one-ray and the packet tracers so that both
// write the same numbers. Each is split in two: what depends only on the drawn box (its planes,
// fractions, attributes: *Box, computed once per box and packet, so the lanes that reach the
// same box share it) and what depends on the ray (*Hit). The one-ray tracer calls both in
// sequence, the packet tracer the first once and the second per lane: the same operations on
// the same values either way.
//
// The drawn children's parent (node nIndex of `level`, cell (px, py, pz)): its decoded normal
// and, Slab, its planes, which every child box of the node reads (the redundant ones their cut,
// the real ones mid-transition their blend); decoded once per node and ray or packet, on first
// use (parentAttr).
struct ParentAttr {
  std::uint64_t index = ~std::uint64_t{0};
  std::uint32_t level = ~0u;
  glm::vec3 n{0.0f};
  SlabPlanes p{};
  // Slab, what the redundant boxes read of the planes besides p: whether they lie across an
  // axis (fitToSlab's test), and their mid-plane and half distance (thinSlab's mid and h / k).
  bool across = false;
  float mid = 0.0f, half = 0.0f;
};
template <bool Slab>
[[gnu::always_inline]] inline const ParentAttr& parentAttr(const Context& cx, const format::LevelView& lv,
                                                           std::uint32_t level, std::uint64_t nIndex, std::uint32_t px,
                                                           std::uint32_t py, std::uint32_t pz, ParentAttr* a) {
  if (a->index != nIndex || a->level != level) {
    a->index = nIndex;
    a->level = level;
    a->n = normalAt<Slab>(lv, nIndex);
    if constexpr (Slab) {
      a->p = slabPlanes(cx, lv, level, nIndex, px, py, pz, a->n);
      const SlabPlanes& p = a->p;
      a->across = std::fabs(p.n.x) > kSlabAcrossAxis || std::fabs(p.n.y) > kSlabAcrossAxis ||
                  std::fabs(p.n.z) > kSlabAcrossAxis;
      a->mid = 0.5f * (p.lo + p.hi);
      a->half = 0.5f * (p.hi - p.lo);
    } else {
      (void)cx, (void)px, (void)py, (void)pz;
    }
  }
  return *a;
}

// A real child of node nIndex (level `level`, the last one walked, cell (px, py, pz)) in `slot`.
// Slab: its cut (clipRealChild's planes; `cut` false where they hold the cell). Its colour and
// facings are filled on the first hit (`shaded`).
struct RealBox {
  std::uint64_t ci = 0;
  bool cut = false;
  glm::vec3 n{0.0f};
  float lo = 0.0f, hi = 0.0f;
  glm::vec3 cn{0.0f};  // Slab: the child's decoded normal (its planes' own), for its shading
  bool shaded = false;
  glm::vec3 color{0.0f};
  Facing parent, child;
};
template <bool Hw, bool Slab>
[[gnu::always_inline]] inline void realBox(const Context& cx, const DrawState& ds, const format::LevelView& lv,
                                           std::uint32_t level, std::uint64_t nIndex, unsigned slot, std::uint32_t px,
                                           std::uint32_t py, std::uint32_t pz, ParentAttr* pa, RealBox* b) {
  b->ci = childIndexOf<Hw>(lv, nIndex, slot);
  b->shaded = false;
  if constexpr (Slab) {
    const format::LevelView& cl = cx.object->view().level(level + 1);
    b->cn = normalAt<true>(cl, b->ci);
    const SlabPlanes c = slabPlanes(cx, cl, level + 1, b->ci, 2 * px + (slot & 1u), 2 * py + ((slot >> 1) & 1u),
                                    2 * pz + ((slot >> 2) & 1u), b->cn);
    if (!ds.transition) {
      b->cut = !c.full;
      b->n = c.n;
      b->lo = c.lo;
      b->hi = c.hi;
      return;
    }
    SlabPlanes p = parentAttr<Slab>(cx, lv, level, nIndex, px, py, pz, pa).p;
    if (p.full && c.full) {  // a convex blend of two planes that hold the cell holds it
      b->cut = false;
      return;
    }
    // Both pairs restricted to the child's cell first: each offset clamped to the cell's own
    // range along that normal (centre +- s/2 |n|_1), which leaves cube ∩ slab as it is, so that
    // a plane far outside the cell (a whole or thick parent) does not hold the blended plane out
    // of the cell until late in w: the planes then move across the cell at an even pace.
    const float s = cx.cellEdge[level + 1];
    const glm::vec3 cc((static_cast<float>(2 * px + (slot & 1u)) + 0.5f) * s,
                       (static_cast<float>(2 * py + ((slot >> 1) & 1u)) + 0.5f) * s,
                       (static_cast<float>(2 * pz + ((slot >> 2) & 1u)) + 0.5f) * s);
    SlabPlanes q = c;
    for (SlabPlanes* x : {&p, &q}) {
      const float m = glm::dot(x->n, cc);
      const float r = 0.5f * s * (std::fabs(x->n.x) + std::fabs(x->n.y) + std::fabs(x->n.z));
      x->lo = vmin(vmax(x->lo, m - r), m + r);
      x->hi = vmin(vmax(x->hi, m - r), m + r);
    }
    const float w = ds.weight;
    b->cut = true;
    b->n = p.n + (q.n - p.n) * w;
    b->lo = p.lo + (q.lo - p.lo) * w;
    b->hi = p.hi + (q.hi - p.hi) * w;
  } else {
    (void)ds, (void)level, (void)px, (void)py, (void)pz, (void)pa;
  }
}
// The ray's hit on that real child, whose cell it enters at te and leaves at tx; [tStart, tEnd)
// the ray's range, og its origin from gridMin (Slab). False when the ray misses the slab in
// this cell; without slabs always a hit at te.
template <bool Slab>
[[gnu::always_inline]] inline bool realHit(const Context& cx, const DrawState& ds, const format::LevelView& lv,
                                           std::uint32_t level, std::uint64_t nIndex, std::uint32_t px,
                                           std::uint32_t py, std::uint32_t pz, ParentAttr* pa, RealBox* b, float te,
                                           float tx, float tStart, float tEnd, float tMin, const glm::vec3& og,
                                           const glm::vec3& d, Hit* hit) {
  if constexpr (Slab) {
    float be = te, bx = tx;
    if ((b->cut && !clipSlab(b->n, b->lo, b->hi, og, d, &be, &bx)) || !(be < bx && bx > tStart && be < tEnd))
      return false;
    te = be;
  } else {
    (void)tx, (void)tStart, (void)tEnd, (void)og;
  }
  const format::LevelView& cl = cx.object->view().level(level + 1);
  if (!b->shaded) {
    b->shaded = true;
    const glm::vec3 cn = Slab ? b->cn : normalAt<false>(cl, b->ci);
    facing(cx, cn, cn, &b->child);
    if (ds.transition) {
      const glm::vec3 pc = colorAt(lv, nIndex), cc = colorAt(cl, b->ci);
      b->color = pc + (cc - pc) * ds.weight;
      const glm::vec3 pn = parentAttr<Slab>(cx, lv, level, nIndex, px, py, pz, pa).n;
      facing(cx, pn, pn, &b->parent);
    } else {
      b->color = colorAt(cl, b->ci);
    }
  }
  hit->t = vmax(te, tMin);
  hit->color = b->color;
  if (ds.transition) {
    const float k0 = facingAt(cx, &b->parent, d), k1 = facingAt(cx, &b->child, d);
    hit->light = k0 + (k1 - k0) * ds.weight;
  } else {
    hit->light = facingAt(cx, &b->child, d);
  }
  hit->id = cx.idBase[level + 1] + static_cast<std::uint32_t>(b->ci);
  hit->key = cx.keyBase | hit->id;
  return true;
}

// The fade index of empty slot `slot` of node i (format::LevelView::fadeIndex, inlined with the
// tracer's popcount: the same integers). A 1.2 file stores none: the mask rule's, one table
// load; a 1.0/1.1 file's stored nibble (the branch is the same for a whole file).
template <bool Hw>
inline unsigned fadeIndexOf(const format::LevelView& lv, std::uint64_t i, unsigned slot) {
  if (lv.fade == nullptr) return format::maskFadeIndex(lv.masks[i], slot);
  const std::uint64_t k = 8 * i - childIndexOf<Hw>(lv, i, 0) +
                          popcountT<Hw>(static_cast<std::uint8_t>(~lv.masks[i] & ((1u << slot) - 1u)));
  return (lv.fade[k / 2] >> (4 * (k & 1))) & 0x0Fu;
}

// A redundant node in child cell `slot` of node nIndex (cell (px, py, pz) of `level`): a
// shrunken box inside the cell with the parent's attributes. Its fractions of the cell per axis
// (lo[a], hi[a]), already mirrored by the rays' `mirror`; under node granularity the node's own
// (its scale), computed here. Slab: the box is cut by its parent's slab (`cut`, planes p).
// `empty`: nothing is drawn (the slab misses the fitted box).
struct RedundantBox {
  float lo[3] = {0.0f, 0.0f, 0.0f}, hi[3] = {0.0f, 0.0f, 0.0f};
  bool empty = false, cut = false;
  SlabPlanes p{};
  bool shaded = false;
  Facing parent;
};
template <bool Hw, bool Slab>
[[gnu::always_inline]] inline void redundantBox(const Context& cx, const DrawState& ds, const format::LevelView& lv,
                                                std::uint32_t level, std::uint64_t nIndex, unsigned slot,
                                                unsigned mirror, std::uint32_t px, std::uint32_t py, std::uint32_t pz,
                                                ParentAttr* pa, RedundantBox* b) {
  const unsigned fi0 = cx.transition == Transition::Center ? format::kFadeInPlace : fadeIndexOf<Hw>(lv, nIndex, slot);
  const unsigned fi = fi0 < format::kDirectionsPerSlot ? fi0 : format::kFadeInPlace;
  float own[6];
  const float* fr = own;
  if (cx.node != nullptr) {
    const NodeCx& n = *cx.node;
    for (int a = 0; a < 3; ++a)
      fractionsFor(n.dir[slot][fi][a], ds.scale, static_cast<Across>(n.across[slot][fi]), ((slot >> a) & 1u) != 0,
                   &own[2 * a], &own[2 * a + 1]);
  } else {
    fr = (*cx.boxFrac)[slot][fi].data();
  }
  b->empty = false;
  b->cut = false;
  b->shaded = false;
  float fitted[6];
  if constexpr (Slab) {
    // Cut by the parent's planes; mid-transition the box first fitted to the slab's extent
    // along the axes it lies across (fitToSlab), or the planes thinned with the box where it
    // lies across none (thinSlab).
    const ParentAttr& par = parentAttr<Slab>(cx, lv, level, nIndex, px, py, pz, pa);
    b->p = par.p;
    const SlabPlanes& p = b->p;
    bool whole = true;
    for (int a = 0; a < 6; ++a) whole = whole && fr[a] == static_cast<float>(a & 1);
    if (!p.full && !whole) {
      if (!par.across) {
        // fitToSlab would leave the fractions as they are (g0 = 0, g1 = 1 on every axis:
        // 0 + 1 * f is f), so it is skipped: the same floats, without its per-box divisions.
        thinSlab(&b->p, par.mid, par.half, fr);
      } else {
        const float sc = cx.cellEdge[level + 1];
        const glm::vec3 cellMin(static_cast<float>(2 * px + (slot & 1u)) * sc,
                                static_cast<float>(2 * py + ((slot >> 1) & 1u)) * sc,
                                static_cast<float>(2 * pz + ((slot >> 2) & 1u)) * sc);
        if (!fitToSlab(p, sc, cellMin, fr, fitted)) {
          b->empty = true;
          return;
        }
        fr = fitted;
      }
    }
    b->cut = !p.full;
  } else {
    (void)px, (void)py, (void)pz, (void)pa;
  }
  for (int a = 0; a < 3; ++a) {
    float lo = fr[2 * a], hi = fr[2 * a + 1];
    if ((mirror >> a) & 1u) {
      const float l2 = 1.0f - hi;
      hi = 1.0f - lo;
      lo = l2;
    }
    b->lo[a] = lo;
    b->hi[a] = hi;
  }
}
// The ray's hit on that box (the cell's mirrored entry/exit planes c0, c1); false when it
// misses.
template <bool Slab>
[[gnu::always_inline]] inline bool redundantHit(const Context& cx, const format::LevelView& lv, std::uint32_t level,
                                                std::uint64_t nIndex, unsigned slot, std::uint32_t px,
                                                std::uint32_t py, std::uint32_t pz, ParentAttr* pa, RedundantBox* b,
                                                const float c0[3], const float c1[3], float tStart, float tEnd,
                                                float tMin, const glm::vec3& og, const glm::vec3& d, Hit* hit) {
  float be = -std::numeric_limits<float>::infinity(), bx = std::numeric_limits<float>::infinity();
  for (int a = 0; a < 3; ++a) {
    be = vmax(be, lerpT(c0[a], c1[a], b->lo[a]));
    bx = vmin(bx, lerpT(c0[a], c1[a], b->hi[a]));
  }
  if constexpr (Slab) {
    // Cut: the box's range narrowed by the slab first and tested once (the narrowed range passes
    // the test only where the box's own does: it lies inside it).
    if (b->cut && !clipSlab(b->p.n, b->p.lo, b->p.hi, og, d, &be, &bx)) return false;
  } else {
    (void)og;
  }
  if (!(be < bx && bx > tStart && be < tEnd)) return false;
  if (!b->shaded) {
    b->shaded = true;
    const glm::vec3 pn = parentAttr<Slab>(cx, lv, level, nIndex, px, py, pz, pa).n;
    facing(cx, pn, pn, &b->parent);
  }
  hit->t = vmax(be, tMin);
  hit->color = colorAt(lv, nIndex);
  hit->light = facingAt(cx, &b->parent, d);
  hit->id = cx.idBase[level] + static_cast<std::uint32_t>(nIndex);
  hit->key = cx.keyBase | (std::uint64_t{1} << 63) | (static_cast<std::uint64_t>(hit->id) << 3) | slot;
  return true;
}
// Per ray: the mirrored slab parameters of the grid cube (t0 entry, t1 exit per axis), the
// range [tStart, tEnd) the clip box and the cull bounds leave, and the mirror bits.
struct RaySetup {
  float t0[3], t1[3];
  float tStart, tEnd;
  unsigned mirror;
};
[[gnu::always_inline]] inline void setupRay(const Context& cx, const glm::vec3& o, const glm::vec3& d, float tMin,
                                            float tMax, float cullLo, float cullHi, RaySetup* r) {
  // Cells are tested against [tStart, tEnd); hits keep t >= tMin (the clamp in the hits).
  r->tStart = vmax(tMin, cullLo);
  r->tEnd = vmin(tMax, cullHi);
  r->mirror = 0;
  for (int a = 0; a < 3; ++a) {
    float da = d[a];
    if (std::fabs(da) < 1e-20f) da = 1e-20f;  // parallel: huge but finite slab parameters
    const float inv = 1.0f / da;
    const float p0 = (cx.gridMin[a] - o[a]) * inv;
    const float p1 = (cx.gridMax[a] - o[a]) * inv;
    const float q0 = (cx.clipMin[a] - o[a]) * inv;
    const float q1 = (cx.clipMax[a] - o[a]) * inv;
    if (da < 0.0f) {
      r->mirror |= 1u << a;
      r->t0[a] = p1;
      r->t1[a] = p0;
      r->tStart = vmax(r->tStart, q1);
      r->tEnd = vmin(r->tEnd, q0);
    } else {
      r->t0[a] = p0;
      r->t1[a] = p1;
      r->tStart = vmax(r->tStart, q0);
      r->tEnd = vmin(r->tEnd, q1);
    }
  }
}

// The tracer body (see pickTrace). Node: node granularity (Context::node); the node's integer
// cell coordinates are tracked and every node entered gets its DrawState (nodeDrawState).
// Slab: the drawn nodes are cut by their slabs (Context::slabs); the coordinates are tracked too.
//
// Start node (Context::start; docs/RUNTIME.md "Tile start node"): `sn`, when not null, is a real
// node whose ancestors are all descended. The ray computes that node's planes as the walk from the
// root would (the same midpoints along the same path: the same floats), and starts there when it
// enters the node no later than its range starts and pierces it within the range. Then every
// cell the root walk tests before the node leaves at or before the node's entry (the cells' planes
// are shared floats), so it fails the range test, and the walk inside the node is the root walk's;
// if that finds no hit, *leave is set to the node's exit when it is inside the range, and the ray
// is walked again from the root with cells tested from there on (cellLo): every cell after the
// node is entered at or after its exit, every other cell leaves at or before it. cellLo narrows
// the cell tests only; the boxes' own tests keep tStart, so the hits are the root walk's.
template <bool Hw, bool Node, bool Slab>
[[gnu::always_inline]] inline bool traceImpl(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax,
                                             float cullLo, float cullHi, const StartNode* sn, float cellLo,
                                             float* leave, Hit* hit, std::uint64_t* visited) {
  constexpr bool kCoords = Node || Slab;
  const format::View& view = cx.object->view();
  const glm::vec3 og = Slab ? o - cx.gridMin : glm::vec3(0.0f);
  RaySetup rs;
  setupRay(cx, o, d, tMin, tMax, cullLo, cullHi, &rs);
  const unsigned mirror = rs.mirror;
  const float tStart = rs.tStart, tEnd = rs.tEnd;
  const float tCell = vmax(tStart, cellLo);  // cells are tested against [tCell, tEnd)
  const float* t0 = rs.t0;
  const float* t1 = rs.t1;
  ++*visited;
  if (!(tStart < tEnd)) return false;
  {
    const float te = vmax(vmax(t0[0], t0[1]), t0[2]);
    const float tx = vmin(vmin(t1[0], t1[1]), t1[2]);
    if (!(te < tx && tx > tCell && te < tEnd)) return false;
    if (cx.lod.drawn_level == 0) {
      const format::LevelView& lv = view.level(0);
      float be = te;
      if constexpr (Slab) {
        const SlabPlanes p = slabPlanes(cx, lv, 0, 0, 0, 0, 0, normalAt<true>(lv, 0));
        float bx = tx;
        if (!p.full && (!clipSlab(p.n, p.lo, p.hi, og, d, &be, &bx) || !(be < bx && bx > tStart && be < tEnd)))
          return false;
      }
      hit->t = vmax(be, tMin);
      hit->color = colorAt(lv, 0);
      hit->light = shadeFactor(cx, normalAt<Slab>(lv, 0), glm::vec3(0.0f, 0.0f, 1.0f), d);
      hit->id = cx.idBase[0];
      hit->key = cx.keyBase | hit->id;
      return true;
    }
  }
  const std::uint32_t last = cx.lod.drawn_level - 1;  // level whose children are drawn (object granularity)
  DrawState objectDraw;
  objectDraw.drawn = true;
  objectDraw.transition = cx.lod.transition;
  objectDraw.weight = cx.lod.weight;
  objectDraw.scale = cx.scale;
  std::uint32_t level = 0;
  // Node granularity: this node's cell coordinates and DrawState.
  std::uint32_t nx = 0, ny = 0, nz = 0;
  DrawState nDraw;
  if constexpr (Node) nDraw = nodeDrawState(*cx.node, 0, 0, 0, 0);
  std::uint64_t nIndex = 0;
  // The node being walked is held in scalars (n*: its mirrored entry, middle and exit planes per
  // axis; nIndex, nMask, nNext, level), so that it stays in registers; `stack` holds the
  // ancestors that still have children to visit after it (a node whose last pierced child is
  // entered is not kept: nothing is left to pop back to). Written field by field, read back
  // field by field: no wide load over narrow stores.
  StackEntry stack[format::kMaxLevels];
  int depth = 0;  // entries in `stack`
  ParentAttr parent;  // the drawn children's parent, decoded on first use
  unsigned nMask = view.level(level).mask(nIndex);
  float n0x = t0[0], n0y = t0[1], n0z = t0[2];
  float n1x = t1[0], n1y = t1[1], n1z = t1[2];
  float nmx = 0.5f * (n0x + n1x), nmy = 0.5f * (n0y + n1y), nmz = 0.5f * (n0z + n1z);
  if (sn != nullptr) {
    // The start node's planes: the walk's child planes along its path.
    float a0x = n0x, a0y = n0y, a0z = n0z, a1x = n1x, a1y = n1y, a1z = n1z, amx = nmx, amy = nmy, amz = nmz;
    for (std::uint32_t k = 0; k < sn->level; ++k) {
      const std::uint32_t sh = sn->level - 1 - k;
      const unsigned m = (((sn->x >> sh) & 1u) | (((sn->y >> sh) & 1u) << 1) | (((sn->z >> sh) & 1u) << 2)) ^ mirror;
      const bool hx = m & 1u, hy = m & 2u, hz = m & 4u;
      const float c0x = hx ? amx : a0x, c0y = hy ? amy : a0y, c0z = hz ? amz : a0z;
      const float c1x = hx ? a1x : amx, c1y = hy ? a1y : amy, c1z = hz ? a1z : amz;
      a0x = c0x;
      a0y = c0y;
      a0z = c0z;
      a1x = c1x;
      a1y = c1y;
      a1z = c1z;
      amx = 0.5f * (c0x + c1x);
      amy = 0.5f * (c0y + c1y);
      amz = 0.5f * (c0z + c1z);
    }
    const float te = vmax(vmax(a0x, a0y), a0z);
    const float tx = vmin(vmin(a1x, a1y), a1z);
    if (te <= tCell && te < tx && tx > tCell && te < tEnd) {
      level = sn->level;
      nIndex = sn->index;
      if constexpr (kCoords) {
        nx = sn->x;
        ny = sn->y;
        nz = sn->z;
      }
      if constexpr (Node) nDraw = sn->draw;
      nMask = view.level(level).mask(nIndex);
      n0x = a0x;
      n0y = a0y;
      n0z = a0z;
      n1x = a1x;
      n1y = a1y;
      n1z = a1z;
      nmx = amx;
      nmy = amy;
      nmz = amz;
      if (tx < tEnd) *leave = tx;
    }
  }
  // Revelles et al.'s first child: the halves the ray is already past on entering the node.
  auto firstChildOf = [&]() {
    const float te = vmax(vmax(n0x, n0y), n0z);
    return (nmx < te ? 1u : 0u) | (nmy < te ? 2u : 0u) | (nmz < te ? 4u : 0u);
  };
  unsigned nNext = firstChildOf();
  for (;;) {
    if (nNext == 8) {
      if (depth == 0) return false;
      const StackEntry& s = stack[--depth];
      nIndex = s.index;
      nMask = s.mask;
      nNext = s.next;
      level = s.level;
      if constexpr (kCoords) {
        nx = s.x;
        ny = s.y;
        nz = s.z;
      }
      if constexpr (Node) nDraw = s.draw;
      n0x = s.t0[0];
      n0y = s.t0[1];
      n0z = s.t0[2];
      nmx = s.tm[0];
      nmy = s.tm[1];
      nmz = s.tm[2];
      n1x = s.t1[0];
      n1y = s.t1[1];
      n1z = s.t1[2];
      continue;
    }
    const unsigned m = nNext;
    const bool hx = m & 1u, hy = m & 2u, hz = m & 4u;
    const float c0x = hx ? nmx : n0x, c0y = hy ? nmy : n0y, c0z = hz ? nmz : n0z;
    const float c1x = hx ? n1x : nmx, c1y = hy ? n1y : nmy, c1z = hz ? n1z : nmz;
    // Next child along the ray: cross the plane the ray leaves this child through; leaving
    // through the node's own far plane ends the node.
    {
      unsigned exitBit = 1u;
      float ex = c1x;
      if (c1y < ex) {
        ex = c1y;
        exitBit = 2u;
      }
      if (c1z < ex) exitBit = 4u;
      nNext = (m & exitBit) ? 8u : (m | exitBit);
    }
    const unsigned slot = m ^ mirror;
    const bool real = (nMask >> slot) & 1u;
    const DrawState& ds = Node ? nDraw : objectDraw;
    const bool drawnHere = Node ? nDraw.drawn : level == last;
    if (!real && !(drawnHere && ds.transition)) continue;
    const float te = vmax(vmax(c0x, c0y), c0z);
    const float tx = vmin(vmin(c1x, c1y), c1z);
    ++*visited;
    // One branch for the three tests (non-short-circuit: all operands are already computed).
    if (!((te < tx) & (tx > tCell) & (te < tEnd))) continue;
    const format::LevelView& lv = view.level(level);
    if (drawnHere) {
      if (real) {
        RealBox b;
        realBox<Hw, Slab>(cx, ds, lv, level, nIndex, slot, nx, ny, nz, &parent, &b);
        if (realHit<Slab>(cx, ds, lv, level, nIndex, nx, ny, nz, &parent, &b, te, tx, tStart, tEnd, tMin, og, d, hit))
          return true;
        continue;
      }
      RedundantBox b;
      redundantBox<Hw, Slab>(cx, ds, lv, level, nIndex, slot, mirror, nx, ny, nz, &parent, &b);
      const float c0[3] = {c0x, c0y, c0z}, c1[3] = {c1x, c1y, c1z};
      if (!b.empty && redundantHit<Slab>(cx, lv, level, nIndex, slot, nx, ny, nz, &parent, &b, c0, c1, tStart, tEnd,
                                         tMin, og, d, hit))
        return true;
      continue;
    }
    // Descend: keep the node only if the ray pierces more of its children after this one.
    if (nNext != 8) {
      StackEntry& s = stack[depth++];
      s.index = nIndex;
      s.mask = nMask;
      s.next = nNext;
      s.level = level;
      if constexpr (kCoords) {
        s.x = nx;
        s.y = ny;
        s.z = nz;
      }
      if constexpr (Node) s.draw = nDraw;
      s.t0[0] = n0x;
      s.t0[1] = n0y;
      s.t0[2] = n0z;
      s.tm[0] = nmx;
      s.tm[1] = nmy;
      s.tm[2] = nmz;
      s.t1[0] = n1x;
      s.t1[1] = n1y;
      s.t1[2] = n1z;
    }
    nIndex = childIndexOf<Hw>(lv, nIndex, slot);
    ++level;
    nMask = view.level(level).mask(nIndex);
    if constexpr (kCoords) {
      nx = 2 * nx + (slot & 1u);
      ny = 2 * ny + ((slot >> 1) & 1u);
      nz = 2 * nz + ((slot >> 2) & 1u);
    }
    if constexpr (Node) nDraw = nodeDrawState(*cx.node, level, nx, ny, nz);
    n0x = c0x;
    n0y = c0y;
    n0z = c0z;
    n1x = c1x;
    n1y = c1y;
    n1z = c1z;
    nmx = 0.5f * (c0x + c1x);
    nmy = 0.5f * (c0y + c1y);
    nmz = 0.5f * (c0z + c1z);
    nNext = firstChildOf();
  }
}

// One ray with the context's start node (traceImpl): from the node, then, without a hit there,
// from the root past the node's exit.
template <bool Hw, bool Node, bool Slab>
[[gnu::always_inline]] inline bool traceFrom(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax,
                                             float cullLo, float cullHi, Hit* hit, std::uint64_t* visited) {
  constexpr float kNone = -std::numeric_limits<float>::infinity();
  float leave = kNone;
  if (traceImpl<Hw, Node, Slab>(cx, o, d, tMin, tMax, cullLo, cullHi, cx.start, kNone, &leave, hit, visited))
    return true;
  if (!(leave > kNone)) return false;
  float unused = kNone;
  return traceImpl<Hw, Node, Slab>(cx, o, d, tMin, tMax, cullLo, cullHi, nullptr, leave, &unused, hit, visited);
}

// ---- Four rays at once (cpu_trace.h, trace4) ----
// A depth-first walk in the octant order of the four rays' common mirror: at each node, every
// child in increasing mirrored index, tested for the lanes still walking. For one ray this
// visits the same cells in the same order as the one-ray walk: a child the ray pierces (entry
// below exit, as floats) holds the node's first child's bits and then the mid planes in the
// order the ray crosses them, which is exactly the Revelles path, and the path's children come
// in increasing mirrored index; children off the path fail the entry < exit test (their lowest
// far plane is at or before their highest near plane). The planes are the same midpoints, lane
// by lane, so every test and every hit is the one-ray tracer's. vmax(a, b) is
// _mm_max_ps(b, a) and vmin(a, b) is _mm_min_ps(b, a), operand order included.
#if defined(__SSE2__)
// Lane operations. max(a, b) is _mm_max_ps(a, b), i.e. a > b ? a : b; the body writes
// vmax(x, y) as max(y, x) and vmin(x, y) as min(y, x).
struct Sse4 {
  using R = __m128;
  static constexpr unsigned N = 4;
  static R set1(float v) { return _mm_set1_ps(v); }
  static R load(const float* p) { return _mm_load_ps(p); }
  static void store(float* p, R v) { _mm_store_ps(p, v); }
  static R add(R a, R b) { return _mm_add_ps(a, b); }
  static R mul(R a, R b) { return _mm_mul_ps(a, b); }
  static R max(R a, R b) { return _mm_max_ps(a, b); }
  static R min(R a, R b) { return _mm_min_ps(a, b); }
  static R lt(R a, R b) { return _mm_cmplt_ps(a, b); }
  static R gt(R a, R b) { return _mm_cmpgt_ps(a, b); }
  static R land(R a, R b) { return _mm_and_ps(a, b); }
  static unsigned mask(R a) { return static_cast<unsigned>(_mm_movemask_ps(a)); }
};
#define SVO_PACKET_V Sse4
#define SVO_PACKET_FN tracePacket4Impl
#define SVO_PACKET_ATTR [[gnu::always_inline]] inline
#include "cpu_packet_body.inc"
#undef SVO_PACKET_V
#undef SVO_PACKET_FN
#undef SVO_PACKET_ATTR
#endif

#if defined(__x86_64__)
// Eight lanes (4 x 2 pixels) with AVX, picked at run time where the CPU has it. Only AVX and
// POPCNT are enabled for it: no FMA, so no multiply-add is fused and every lane computes what
// the one-ray tracer does.
#define SVO_AVX [[gnu::target("avx"), gnu::always_inline]] static inline
struct Avx8 {
  using R = __m256;
  static constexpr unsigned N = 8;
  SVO_AVX R set1(float v) { return _mm256_set1_ps(v); }
  SVO_AVX R load(const float* p) { return _mm256_load_ps(p); }
  SVO_AVX void store(float* p, R v) { _mm256_store_ps(p, v); }
  SVO_AVX R add(R a, R b) { return _mm256_add_ps(a, b); }
  SVO_AVX R mul(R a, R b) { return _mm256_mul_ps(a, b); }
  SVO_AVX R max(R a, R b) { return _mm256_max_ps(a, b); }
  SVO_AVX R min(R a, R b) { return _mm256_min_ps(a, b); }
  SVO_AVX R lt(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_LT_OQ); }
  SVO_AVX R gt(R a, R b) { return _mm256_cmp_ps(a, b, _CMP_GT_OQ); }
  SVO_AVX R land(R a, R b) { return _mm256_and_ps(a, b); }
  SVO_AVX unsigned mask(R a) { return static_cast<unsigned>(_mm256_movemask_ps(a)); }
};
#undef SVO_AVX
#define SVO_PACKET_V Avx8
#define SVO_PACKET_FN tracePacket8Impl
#define SVO_PACKET_ATTR [[gnu::target("avx,popcnt")]] static
#include "cpu_packet_body.inc"
#undef SVO_PACKET_V
#undef SVO_PACKET_FN
#undef SVO_PACKET_ATTR
#endif

// Every entry point below picks the slab variant once per ray (or packet) from Context::slabs
// and tail-calls a tracer compiled for it (kept out of line): one predictable branch before the
// walk and none in it, so cube rendering runs the same code it ran before slabs existed.
template <bool Node, bool Slab>
[[gnu::noinline]] bool tracePortableT(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax,
                                      float cullLo, float cullHi, Hit* hit, std::uint64_t* visited) {
  return traceFrom<false, Node, Slab>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited);
}
template <bool Node>
bool tracePortable(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax, float cullLo, float cullHi,
                   Hit* hit, std::uint64_t* visited) {
  return cx.slabs ? tracePortableT<Node, true>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited)
                  : tracePortableT<Node, false>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited);
}
#if defined(__x86_64__) || defined(__i386__)
template <bool Node, bool Slab>
[[gnu::target("popcnt"), gnu::noinline]] bool tracePopcntT(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin,
                                                           float tMax, float cullLo, float cullHi, Hit* hit,
                                                           std::uint64_t* visited) {
  return traceFrom<true, Node, Slab>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited);
}
template <bool Node>
[[gnu::target("popcnt")]] bool tracePopcnt(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax,
                                           float cullLo, float cullHi, Hit* hit, std::uint64_t* visited) {
  return cx.slabs ? tracePopcntT<Node, true>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited)
                  : tracePopcntT<Node, false>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited);
}
}  // namespace
TraceFn pickTrace(bool node) {
  if (__builtin_cpu_supports("popcnt")) return node ? tracePopcnt<true> : tracePopcnt<false>;
  return node ? tracePortable<true> : tracePortable<false>;
}
#if defined(__SSE2__)
namespace {
template <bool Node, bool Slab>
[[gnu::noinline]] unsigned trace4PortableT(const Context& cx, const glm::vec3* o, const glm::vec3* d, unsigned lanes,
                                           float tMin, float tMax, float cullLo, float cullHi, Hit* hits,
                                           std::uint64_t* visited) {
  return tracePacket4Impl<false, Node, Slab>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited);
}
template <bool Node>
unsigned trace4Portable(const Context& cx, const glm::vec3* o, const glm::vec3* d, unsigned lanes, float tMin,
                        float tMax, float cullLo, float cullHi, Hit* hits, std::uint64_t* visited) {
  return cx.slabs ? trace4PortableT<Node, true>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited)
                  : trace4PortableT<Node, false>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited);
}
template <bool Node, bool Slab>
[[gnu::target("popcnt"), gnu::noinline]] unsigned trace4PopcntT(const Context& cx, const glm::vec3* o,
                                                                const glm::vec3* d, unsigned lanes, float tMin,
                                                                float tMax, float cullLo, float cullHi, Hit* hits,
                                                                std::uint64_t* visited) {
  return tracePacket4Impl<true, Node, Slab>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited);
}
template <bool Node>
[[gnu::target("popcnt")]] unsigned trace4Popcnt(const Context& cx, const glm::vec3* o, const glm::vec3* d,
                                                unsigned lanes, float tMin, float tMax, float cullLo, float cullHi,
                                                Hit* hits, std::uint64_t* visited) {
  return cx.slabs ? trace4PopcntT<Node, true>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited)
                  : trace4PopcntT<Node, false>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited);
}
template <bool Node>
unsigned trace8Avx(const Context& cx, const glm::vec3* o, const glm::vec3* d, unsigned lanes, float tMin, float tMax,
                   float cullLo, float cullHi, Hit* hits, std::uint64_t* visited) {
  return cx.slabs ? tracePacket8Impl<true, Node, true>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited)
                  : tracePacket8Impl<true, Node, false>(cx, o, d, lanes, tMin, tMax, cullLo, cullHi, hits, visited);
}
}  // namespace
PacketTracer pickPacketTracer(unsigned maxLanes, bool node) {
  if (maxLanes < 4) return {};
  const bool avx = __builtin_cpu_supports("avx") && __builtin_cpu_supports("popcnt");
  if (avx && maxLanes >= 8) return {node ? trace8Avx<true> : trace8Avx<false>, 4, 2};
  if (__builtin_cpu_supports("popcnt")) return {node ? trace4Popcnt<true> : trace4Popcnt<false>, 2, 2};
  return {node ? trace4Portable<true> : trace4Portable<false>, 2, 2};
}
#else
PacketTracer pickPacketTracer(unsigned, bool) { return {}; }
#endif
namespace {
#else
template <bool Node, bool Slab>
[[gnu::noinline]] bool traceBuiltinT(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax,
                                     float cullLo, float cullHi, Hit* hit, std::uint64_t* visited) {
  return traceFrom<true, Node, Slab>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited);
}
template <bool Node>
bool traceBuiltin(const Context& cx, glm::vec3 o, glm::vec3 d, float tMin, float tMax, float cullLo, float cullHi,
                  Hit* hit, std::uint64_t* visited) {
  return cx.slabs ? traceBuiltinT<Node, true>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited)
                  : traceBuiltinT<Node, false>(cx, o, d, tMin, tMax, cullLo, cullHi, hit, visited);
}
}  // namespace
TraceFn pickTrace(bool node) { return node ? traceBuiltin<true> : traceBuiltin<false>; }
PacketTracer pickPacketTracer(unsigned, bool) { return {}; }
namespace {
#endif

}  // namespace

void initContext(const SvoObject& object, const RenderOptions& options, double lambda, BoxFracTable* table,
                 Context* out) {
  Context& cx = *out;
  cx = Context{};
  cx.object = &object;
  cx.transition = options.transition;
  cx.lod = splitLod(object.levelCount(), lambda, options.transition, options.rounding);
  cx.scale = shrinkScale(options.shrink, cx.lod.weight);
  const Bounds grid = object.gridBounds();
  cx.gridMin = grid.min;
  cx.gridMax = grid.max;
  const Bounds clip = clipBox(object, cx.lod);
  cx.clipMin = clip.min;
  cx.clipMax = clip.max;
  cx.boxFrac = table;
  cx.slabs = options.voxel_shape == VoxelShape::Auto && object.hasSlabs();
  for (std::uint32_t l = 0; l < object.levelCount() && l < format::kMaxLevels; ++l) {
    cx.cellEdge[l] = object.cellSize(l);
    cx.idBase[l] = object.nodeIds().base(l);
  }
  for (unsigned slot = 0; slot < format::kDirectionSlots; ++slot) {
    for (unsigned k = 0; k < format::kDirectionsPerSlot; ++k) {
      const float* dir = object.direction(slot, k);
      const Across across = acrossFor(dir, options);
      for (int a = 0; a < 3; ++a)
        fractionsFor(dir[a], cx.scale, across, ((slot >> a) & 1u) != 0, &(*table)[slot][k][2 * a],
                     &(*table)[slot][k][2 * a + 1]);
    }
  }

}

DrawState nodeDrawStateBand(const NodeCx& n, std::uint32_t level, float d2) {
  DrawState ds;
  ds.drawn = true;
  const bool blend = n.transition != Transition::Discrete;
  if (!blend) return ds;  // discrete: the children as full cells, no weight
  const double lambda = n.fn.lambdaAt(std::sqrt(static_cast<double>(d2)));
  const LodSplit sp = splitLod(n.levelCount, lambda, n.transition, n.rounding);
  ds.transition = true;
  if (sp.drawn_level == level + 1) {
    ds.transition = sp.transition;
    ds.weight = sp.weight;
  } else if (sp.drawn_level < level + 1) {
    ds.weight = 0.0f;  // entered below what its own lambda asks (a nearer ancestor committed to this level)
  } else {
    ds.weight = std::nextafter(1.0f, 0.0f);  // the threshold's rounding: lambda just reaches the next level
  }
  ds.scale = shrinkScale(n.shrink, ds.weight);
  return ds;
}

void initNodeLod(const SvoObject& object, const RenderOptions& options, const glm::vec3& eye, NodeCx* out,
                 Context* cx) {
  NodeCx& n = *out;
  n = NodeCx{};
  n.fn = options.node_lod;
  n.eye = eye - cx->gridMin;  // nodeDrawState measures from the grid's corner
  n.extent = cx->gridMax - cx->gridMin;
  n.levelCount = object.levelCount();
  n.transition = options.transition;
  n.rounding = options.rounding;
  n.shrink = options.shrink;
  // The grid's farthest corner from the eye: a level whose threshold reaches it needs no distances.
  double gridFar2 = 0.0;
  for (int k = 0; k < 8; ++k) {
    const glm::dvec3 p((k & 1) ? n.extent.x : 0.0f, (k & 2) ? n.extent.y : 0.0f, (k & 4) ? n.extent.z : 0.0f);
    const glm::dvec3 v = p - glm::dvec3(n.eye);
    gridFar2 = std::max(gridFar2, glm::dot(v, v));
  }
  const bool discrete = options.transition == Transition::Discrete;
  const bool nearest = options.rounding == Rounding::Nearest;
  const std::uint32_t finest = n.levelCount > 0 ? n.levelCount - 1 : 0;
  for (std::uint32_t l = 0; l < format::kMaxLevels; ++l) {
    n.cell[l] = n.extent / static_cast<float>(std::uint64_t{1} << l);
    // The smallest lambda whose split draws deeper than level l + 1; at the level above the
    // finest, the smallest that draws the finest level without transition.
    double value = static_cast<double>(l) + (discrete ? (nearest ? 1.5 : 2.0) : 1.0);
    if (l + 1 >= finest) value = static_cast<double>(finest) - (discrete && nearest ? 0.5 : 0.0);
    const double dist = n.fn.distanceFor(value);
    float d2 = -1.0f;
    if (dist >= 0.0) {
      const double sq = dist * dist;
      d2 = sq >= static_cast<double>(std::numeric_limits<float>::max()) ? std::numeric_limits<float>::max()
                                                                       : static_cast<float>(sq);
    }
    n.near2[l] = d2;
    n.always[l] = dist >= 0.0 && dist * dist > gridFar2 * (1.0 + 1e-6);
  }
  for (unsigned slot = 0; slot < format::kDirectionSlots; ++slot) {
    for (unsigned k = 0; k < format::kDirectionsPerSlot; ++k) {
      const float* dir = object.direction(slot, k);
      const Across across = acrossFor(dir, options);
      for (int a = 0; a < 3; ++a) n.dir[slot][k][a] = dir[a];
      n.across[slot][k] = static_cast<std::uint8_t>(across);
    }
  }
  cx->node = &n;
  // The root's split: the largest lambda of any node (its nearest point is the nearest of all).
  LodSplit rootSplit;
  {
    const glm::vec3 lo = cx->gridMin, hi = cx->gridMax;
    const glm::vec3 g = glm::max(glm::max(lo - eye, eye - hi), glm::vec3(0.0f));
    rootSplit = splitLod(n.levelCount, n.fn.lambdaAt(std::sqrt(static_cast<double>(glm::dot(g, g)))),
                         options.transition, options.rounding);
  }
  cx->lod = rootSplit;
  {
    // The root alone (or the object of one level): its own clip box, not options.lambda's.
    const Bounds clip = clipBox(object, rootSplit);
    cx->clipMin = clip.min;
    cx->clipMax = clip.max;
  }
  if (cx->lod.drawn_level > 0) {
    // Some node draws level >= 1: the clip box of the coarsest level any node draws. Every
    // node's nearest point is no farther than the farthest corner of the object's bounds that
    // it holds, so the farthest corner's lambda bounds every node's from below.
    const Bounds b = object.bounds();
    float far2 = 0.0f;
    for (int k = 0; k < 8; ++k) {
      const glm::vec3 p((k & 1) ? b.max.x : b.min.x, (k & 2) ? b.max.y : b.min.y, (k & 4) ? b.max.z : b.min.z);
      far2 = std::max(far2, glm::dot(p - eye, p - eye));
    }
    LodSplit coarse = splitLod(n.levelCount, n.fn.lambdaAt(std::sqrt(static_cast<double>(far2))),
                               options.transition, options.rounding);
    if (!std::isfinite(far2) || coarse.drawn_level < 1) coarse.drawn_level = 1;
    const Bounds clip = clipBox(object, coarse);
    cx->clipMin = clip.min;
    cx->clipMax = clip.max;
  }
}

}  // namespace svo::runtime::detail
