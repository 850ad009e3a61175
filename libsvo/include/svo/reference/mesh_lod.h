// svo/reference/mesh_lod.h
// Brief: the mesh LOD chain baseline of ../shared/MEASURE.md (what a user would pick instead of
// voxel LOD): meshoptimizer simplification, triangle count halved per step, error in world units
// accumulated across the chain, memory per LOD, and discrete switching by screen-space error.
//
// Chain. LOD 0 is the input scene. Before the first simplification the vertices of each part
// that share a position are merged (meshoptimizer cannot collapse across the attribute seams of
// a mesh stored as separate corners, e.g. Wuson.ply with 3 vertices per triangle): a merged
// vertex gets the normalised sum of its corners' normals and its first corner's colour and uv
// (so LODs >= 1 do not keep texture seams). LOD k+1 simplifies every part of LOD k with
// meshopt_simplify(target = floor(triangles * ratio) triangles, target_error = 1 (no error
// limit: the triangle target decides), options 0) and keeps the vertices' attributes (positions,
// normals, colours, uvs, material), the referenced vertices compacted in first-use order.
// meshopt_simplify reports a relative error; times meshopt_simplifyScale(part positions) it is
// world units. step_error = max over parts; error(k+1) = error(k) + step_error(k+1) (triangle
// inequality: a bound on the distance of LOD k+1 from LOD 0), so error never decreases. The chain
// stops at the first LOD with at most min_triangles triangles, when a step removes less than
// 10% of the triangles (meshoptimizer cannot go further), or after max_steps steps.
//
// Memory per LOD (a typical GPU vertex layout, no compression): per vertex 12 bytes position
// (3 x float) + 12 bytes normal (3 x float, when the part has normals) + 8 bytes uv (2 x float,
// when the part has uvs) + 4 bytes colour (RGBA8, when the part has vertex colours); per triangle
// 12 bytes index (3 x uint32). Textures are not counted (they are the same at every LOD).
//
// Switching. A LOD of error e seen from a camera whose nearest bounds point is at view-axis depth
// d projects to p = e * H / (2 d tan(fovy/2)) pixels (MEASURE.md's voxel footprint with h = e;
// the same nearest-point depth as the SVO's screen-error policy). selectLod() picks the coarsest
// LOD with p < pixel_target (1 px); a camera whose view-axis depth to the nearest bounds corner
// is <= 0 gets LOD 0.
#pragma once

#include "svo/bake/error.h"
#include "svo/bake/scene.h"
#include "svo/runtime/camera.h"

#include <cstddef>
#include <cstdint>
#include <vector>

namespace svo::reference {

struct MeshLod {
  bake::Scene scene;              // the LOD's triangles with their attributes
  std::uint64_t triangles = 0;
  std::uint64_t vertices = 0;     // after compaction
  double step_error = 0.0;        // world units, this step alone (0 for LOD 0)
  double error = 0.0;             // world units, accumulated (0 for LOD 0)
  std::uint64_t vertex_bytes = 0;  // layout above
  std::uint64_t index_bytes = 0;
  std::uint64_t bytes() const { return vertex_bytes + index_bytes; }
};

struct MeshLodOptions {
  double ratio = 0.5;                 // triangles kept per step, in (0, 1)
  std::uint64_t min_triangles = 64;   // floor
  std::uint32_t max_steps = 32;
};

// Bytes per vertex of `part` in the layout above.
std::uint32_t vertexStride(const bake::MeshPart& part);
// Vertex and index bytes of a scene in the layout above.
void sceneBytes(const bake::Scene& scene, std::uint64_t* vertex_bytes, std::uint64_t* index_bytes);

// Builds the chain (chain[0] = a copy of `scene`). Errors: InvalidArgument (ratio outside (0,1)),
// InvalidInput (a scene with no triangles or an index out of range). Deterministic.
bake::Error buildLodChain(const bake::Scene& scene, const MeshLodOptions& options,
                          std::vector<MeshLod>* chain);

// Pixels that a world-space error `error` projects to for `camera` at the nearest point of
// `bounds` (see above); +infinity when that point is at or behind the eye plane.
double projectedErrorPixels(double error, const runtime::Camera& camera, const runtime::Bounds& bounds);

// Index of the coarsest LOD whose projected error is under `pixel_target` pixels (0 if none).
std::size_t selectLod(const std::vector<MeshLod>& chain, const runtime::Camera& camera,
                      const runtime::Bounds& bounds, double pixel_target = 1.0);

}  // namespace svo::reference
