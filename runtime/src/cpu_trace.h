// runtime/src/cpu_trace.h (internal, not installed)
// Brief: the CPU ray tracer's core shared by the object renderer (cpu_renderer.cpp) and the
// scene renderer (scene_renderer.cpp): one ray through one object's octree, in the object's
// space, down to the drawn level, with the transitions of renderer.h.
#pragma once

#include "svo/runtime/camera.h"
#include "svo/runtime/renderer.h"
#include "svo/runtime/shading.h"

#include <glm/common.hpp>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include <array>
#include <cmath>
#include <cstdint>

namespace svo::runtime::detail {

struct Hit {
  float t = 0.0f;
  glm::vec3 color{0.0f};   // sRGB in [0,1]
  // Shader::light of the node's normal and the ray; for a real child mid-transition the
  // parent's and the child's factors interpolated by w (renderer.h).
  float light = 0.0f;
  std::uint32_t id = 0;
  std::uint64_t key = 0;   // distinct per drawn box
};

// format::decodeNormalOct16(packed) as a vector, bit for bit (the slab tracers decode a normal
// per drawn box; the per-byte first step comes from a table).
glm::vec3 decodeNormal(std::uint16_t packed);

// Per slot and fade index: a redundant box's per-axis world fractions [lo, hi] in its cell.
using BoxFracTable = std::array<std::array<std::array<float, 6>, format::kDirectionsPerSlot>, format::kDirectionSlots>;

// View-dependent LOD (RenderOptions::node_lod, renderer.h NodeLod): what the tracers need to give
// every node its own lambda. Built once per render and object basis (initNodeLod).
struct NodeCx {
  NodeLod fn;
  glm::vec3 eye{0.0f};     // the camera's eye in the object's space
  glm::vec3 extent{0.0f};  // the root cell's edges (gridMax - gridMin)
  std::uint32_t levelCount = 0;
  Transition transition = Transition::Paper;
  Rounding rounding = Rounding::Nearest;
  ShrinkCurve shrink = ShrinkCurve::Area;
  // near2[l]: a node of level l whose nearest point is at a squared distance <= this from the
  // eye is descended (its lambda splits into a drawn level deeper than l + 1), or, at the level
  // above the finest, draws the finest level without transition; -1: none is. always[l]: every
  // node of level l is (near2 reaches the grid's farthest corner), so none needs its distance.
  float near2[format::kMaxLevels] = {};
  bool always[format::kMaxLevels] = {};
  glm::vec3 cell[format::kMaxLevels];  // a level's cell edges
  // Per slot and fade index: the fade direction's components and the rule across it (the
  // redundant boxes' fractions are computed per node, for the node's own scale).
  float dir[format::kDirectionSlots][format::kDirectionsPerSlot][3] = {};
  std::uint8_t across[format::kDirectionSlots][format::kDirectionsPerSlot] = {};
};

// How the children of one node are drawn: `drawn` false: the node is descended (its children
// are nodes to walk); true: its children are the drawn level, with `transition` (redundant boxes
// and interpolation in play), the weight w and the redundant boxes' scale s.
struct DrawState {
  bool drawn = false;
  bool transition = false;
  float weight = 0.0f;
  float scale = 1.0f;
};

// A tile's start node (docs/RUNTIME.md "Tile start node"; tileStartNode below): a real node that
// the tracers are walked from instead of the root, for the rays that enter it no later than
// their range starts. Its ancestors are all descended (none of them draws its children).
struct StartNode {
  std::uint64_t index = 0;
  std::uint32_t level = 0;          // > 0 (the root needs no start node)
  std::uint32_t x = 0, y = 0, z = 0;  // its cell coordinates at `level`
  DrawState draw;                   // node granularity: its DrawState
};

struct Context {
  const SvoObject* object = nullptr;
  const Shader* shader = nullptr;
  LodSplit lod;
  Transition transition = Transition::Paper;
  float scale = 1.0f;  // redundant-node scale s
  glm::vec3 gridMin{0.0f}, gridMax{0.0f};
  // Rays are clipped to this box: the header bounds grown to whole cells of the coarsest level
  // drawn, plus one cell, so it holds every drawn box. Pruning with it never changes a hit.
  glm::vec3 clipMin{0.0f}, clipMax{0.0f};
  // The redundant boxes' fractions (initContext fills the table it is given; shared by every
  // context of the same object and lambda).
  const BoxFracTable* boxFrac = nullptr;
  // Scenes: an instance placed by a transform other than the identity shades with its normals
  // taken to world space by the inverse transpose of the transform's linear part (the light is
  // a world vector); the two-sided test needs no change (n . d keeps its sign under the pair).
  bool worldNormals = false;
  glm::mat3 normalMatrix{1.0f};
  // Added to every voxel key (renderer.h: distinct boxes), e.g. the instance index << 35.
  std::uint64_t keyBase = 0;
  // Node granularity: null for one lambda for the whole object (lod above).
  const NodeCx* node = nullptr;
  // Voxel shape (renderer.h VoxelShape, docs/RUNTIME.md "Voxel shape: slabs"): true when the
  // drawn nodes are cut by the file's slabs. The tracers pick their slab variant once per ray
  // from it, so cube rendering has no per-hit cost. cellEdge[l]: a level's cell edge in the
  // object's space (the slabs' planes are in coordinates from gridMin).
  bool slabs = false;
  float cellEdge[format::kMaxLevels] = {};
  // idBase[l]: the id of level l's node 0 (SvoObject::nodeIds), so a hit's id is one addition.
  std::uint32_t idBase[format::kMaxLevels] = {};
  // The tile's start node, or null: every ray from the root. Set on a per-tile copy of the
  // context (the renderer's tile loop); never changes a hit (tileStartNode).
  const StartNode* start = nullptr;
};

// The DrawState of the node of `level` at integer cell coordinates (x, y, z) of that level under
// node granularity (renderer.h NodeLod): descended when nearer than descend2, else its children
// drawn with the split of its own lambda, clamped so that it is never coarser than level + 1.
// Inline: the tracers call it for every node a ray enters. The squared distance and the
// threshold test are done here; only a node in its transition band (drawn, with a weight from
// the logarithm of its distance) calls out (nodeDrawStateBand).
inline float nodeDistance2(const NodeCx& n, std::uint32_t level, std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  // The nearest point of the node's cell to the eye (coordinates from the grid's corner).
  const glm::vec3& cell = n.cell[level];
  const float c[3] = {static_cast<float>(x), static_cast<float>(y), static_cast<float>(z)};
  float d2 = 0.0f;
  for (int a = 0; a < 3; ++a) {
    const float lo = c[a] * cell[a], hi = lo + cell[a];
    const float e = n.eye[a];
    const float g = e < lo ? lo - e : (e > hi ? e - hi : 0.0f);
    d2 += g * g;
  }
  return d2;
}
// The DrawState of a node of `level` at squared distance d2 beyond its level's threshold.
DrawState nodeDrawStateBand(const NodeCx& n, std::uint32_t level, float d2);
inline DrawState nodeDrawState(const NodeCx& n, std::uint32_t level, std::uint32_t x, std::uint32_t y,
                               std::uint32_t z) {
  const bool last = level + 1 >= n.levelCount - 1;  // its children are the finest level
  float d2 = 0.0f;
  if (!n.always[level]) d2 = nodeDistance2(n, level, x, y, z);
  if (n.always[level] || d2 <= n.near2[level]) {
    DrawState ds;
    ds.drawn = last;  // descended, or the finest level without transition
    return ds;
  }
  return nodeDrawStateBand(n, level, d2);
}
// nodeDrawState(...).drawn without the weight (the tile beam needs no more).
inline bool nodeDrawn(const NodeCx& n, std::uint32_t level, std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  if (level + 1 >= n.levelCount - 1) return true;
  if (n.always[level]) return false;
  return !(nodeDistance2(n, level, x, y, z) <= n.near2[level]);
}

// Fills `n` for drawing `object` with `options` (node_lod enabled) from a camera whose eye is
// `eye` in the object's space. Sets cx->node to &n and cx->lod to the root's split (drawn_level
// 0 when the root alone is drawn, else at least 1), cx->clipMin/Max to the clip box of the
// coarsest level any node draws.
void initNodeLod(const SvoObject& object, const RenderOptions& options, const glm::vec3& eye, NodeCx* n,
                 Context* cx);

// Builds the context for drawing `object` at `lambda` with `options`' transition and shape.
void initContext(const SvoObject& object, const RenderOptions& options, double lambda, BoxFracTable* table,
                 Context* cx);

// Traces one ray (origin o, direction d, in the object's space) against the boxes the context
// draws, hits with t in [tMin, tMax) only (the hit's t is clamped up to tMin: a ray starting
// inside a box sees it at tMin). Returns true on a hit; `visited` counts cell/box tests.
// [cullLo, cullHi] is a range of t known to hold the first hit if there is one (a tile beam,
// below; -inf/+inf when nothing is known): cells the ray leaves before cullLo or enters after
// cullHi are skipped, which changes which cells are tested but never the hit.
using TraceFn = bool (*)(const Context&, glm::vec3 o, glm::vec3 d, float tMin, float tMax, float cullLo,
                         float cullHi, Hit*, std::uint64_t* visited);
// The fastest tracer this CPU runs (hardware popcount where present); same results. `node`:
// the one for contexts with node granularity (Context::node set).
TraceFn pickTrace(bool node = false);

// Packets (RenderOptions::packet_lanes): a small block of rays walked together, one SIMD lane each
// (2 x 2 with SSE2, 4 x 2 with AVX where the CPU has it; x86-64). Lanes whose bit is set in
// `lanes` are traced, each getting exactly the one-ray tracer's hit (the same cells tested in
// the same order per ray; cpu_trace.cpp says why); returns the mask of lanes that hit, or
// kPacketFallback when the packet cannot be walked together (the rays' direction signs differ,
// or only the root is drawn): then nothing was written and the caller traces the rays one by
// one. `visited` counts the lanes tested per cell. Lane l is pixel (l % width, l / width) of
// the block.
inline constexpr unsigned kPacketFallback = 0x100;
using TracePacketFn = unsigned (*)(const Context&, const glm::vec3* o, const glm::vec3* d, unsigned lanes,
                                   float tMin, float tMax, float cullLo, float cullHi, Hit* hits,
                                   std::uint64_t* visited);
struct PacketTracer {
  TracePacketFn fn = nullptr;  // nullptr where there is none
  std::uint32_t width = 0, height = 0;
};
// The widest this CPU runs with at most `maxLanes` lanes (none below 4); `node` as pickTrace.
PacketTracer pickPacketTracer(unsigned maxLanes, bool node = false);

// ---- Tile beam (docs/RUNTIME.md "Tile beam"; Laine and Karras's beam optimisation in a
// conservative form) ----
// The rays of a pixel rectangle lie in a frustum: four half-spaces n . p + w >= 0 of the
// object's space (each through the eye for a perspective camera), one pixel wider on every side
// than the rectangle's pixel centres, so rounding cannot put a ray outside. `t` of a point is
// the ray parameter at which any ray of the basis reaches its depth: t(p) = g . p + gw (the
// third row of the inverse of [right up forward], exact for both projections).
struct TileFrustum {
  glm::vec3 n[4];
  float w[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  glm::vec3 g{0.0f, 0.0f, 1.0f};
  float gw = 0.0f;
  glm::vec3 eye{0.0f};  // the basis's eye, for error bounds relative to it
  unsigned mirror = 0;  // sign bits (x 1, y 2, z 4) of the block's mean ray direction
};
// The frustum of pixels [x0, x1) x [y0, y1) of `basis` (any basis cameraBasis or objectBasis
// gives; false when the basis is singular, then no beam is used).
bool tileFrustum(const CameraBasis& basis, std::uint32_t x0, std::uint32_t y0, std::uint32_t x1,
                 std::uint32_t y1, TileFrustum* out);
// A range of t that holds the first hit of every ray of the frustum: lo is the lowest t of the
// real nodes of the level whose children are drawn (drawn level - 1) that the frustum may
// touch (under node granularity: the nodes whose DrawState is drawn), less a rounding margin
// (every drawn box, real or redundant, lies in such a node); hi is
// +inf. `any` false: no ray of the frustum can hit. Walked front to back; a subtree whose box
// cannot lower lo is not descended. `nodes` counts the boxes tested (the beam's own cost,
// reported apart from the rays' cell tests).
struct BeamRange {
  bool any = false;
  float lo = 0.0f, hi = 0.0f;
};
BeamRange beamRange(const Context& cx, const TileFrustum& f, std::uint64_t* nodes);
// The start node of the rays of pixels [x0, x1) x [y0, y1) of `basis` (the context's space)
// whose range of t starts at `lo` (the beam's low end, or later): the deepest real node whose
// cell holds the section of the tile's frustum between lo and lo plus half its own cell edge, and
// whose ancestors are descended (object granularity: no deeper than the level whose children are
// drawn; node granularity: no deeper than the first node that draws its children). False when
// that is the root. The choice only decides how many cells are tested: each ray checks it
// exactly (cpu_trace.cpp, startAt) and the hits are the same for any start node.
bool tileStartNode(const Context& cx, const CameraBasis& basis, std::uint32_t x0, std::uint32_t y0, std::uint32_t x1,
                   std::uint32_t y1, float lo, StartNode* out);
// False when the box [mn, mx] lies wholly outside one of the frustum's planes (no ray of the
// frustum can touch it), with the same rounding pad as beamRange; true otherwise. Inline: the
// scene renderer tests every BVH node a tile's frustum reaches.
inline bool frustumMayTouch(const TileFrustum& f, const glm::vec3& mn, const glm::vec3& mx) {
  const glm::vec3 c = 0.5f * (mn + mx) - f.eye, h = 0.5f * (mx - mn);
  for (int i = 0; i < 4; ++i) {
    const glm::vec3 an = glm::abs(f.n[i]);
    const float sd = glm::dot(f.n[i], c) + glm::dot(an, h) + f.w[i];
    const float pad = 1e-5f * (glm::dot(an, glm::abs(c) + h) + std::fabs(f.w[i]));
    if (sd < -pad) return false;
  }
  return true;
}


}  // namespace svo::runtime::detail
