// runtime/src/cpu_trace.h (internal, not installed)
// Brief: the CPU ray tracer's core shared by the object renderer (cpu_renderer.cpp) and the
// scene renderer (scene_renderer.cpp): one ray through one object's octree, in the object's
// space, down to the drawn level, with the transitions of renderer.h.
#pragma once

#include "svo/runtime/renderer.h"
#include "svo/runtime/shading.h"

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include <array>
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

// Per slot and fade index: a redundant box's per-axis world fractions [lo, hi] in its cell.
using BoxFracTable = std::array<std::array<std::array<float, 6>, format::kDirectionsPerSlot>, format::kDirectionSlots>;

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
};

// Builds the context for drawing `object` at `lambda` with `options`' transition and shape.
void initContext(const SvoObject& object, const RenderOptions& options, double lambda, BoxFracTable* table,
                 Context* cx);

// Traces one ray (origin o, direction d, in the object's space) against the boxes the context
// draws, hits with t in [tMin, tMax) only (the hit's t is clamped up to tMin: a ray starting
// inside a box sees it at tMin). Returns true on a hit; `visited` counts cell/box tests.
using TraceFn = bool (*)(const Context&, glm::vec3 o, glm::vec3 d, float tMin, float tMax, Hit*, std::uint64_t* visited);
// The fastest tracer this CPU runs (hardware popcount where present); same results.
TraceFn pickTrace();


}  // namespace svo::runtime::detail
