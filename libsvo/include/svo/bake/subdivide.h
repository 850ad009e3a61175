// svo/bake/subdivide.h
// Brief: uniform Loop subdivision of a triangle mesh (OpenMesh's
// Subdivider::Uniform::LoopT) until it has at least a requested number of triangles, and a
// binary PLY writer for the result: large, smooth inputs made from real models for benchmarks
// (svo-subdivide, scripts/make-subdivided; docs/BENCHMARKS.md, "Large inputs").
// Every Loop step splits each triangle into four: after k steps a mesh of F triangles has
// exactly F * 4^k, and a closed mesh keeps its Euler characteristic V - E + F. Deterministic:
// single-threaded, the same input gives the same output on every run.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/import.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"

namespace svo::bake {

// One indexed triangle list.
struct TriangleMesh {
  std::vector<std::array<float, 3>> positions;
  // Empty, or one linear RGBA colour per vertex (as Scene colours: linear, [0,1]).
  std::vector<std::array<float, 4>> colors;
  std::vector<std::array<std::uint32_t, 3>> triangles;  // indices into positions
};

// The most triangles a subdivision may produce by default: the import limit, so that svo-bake
// (and any other importScene() caller) can read the result.
inline constexpr std::uint64_t kSubdivideDefaultMaxTriangles = kImportMaxTriangles;
// Peak-memory model of subdivideLoop() and writeMeshPly() (bytes they allocate; the process's
// loaded libraries, about 120 MiB resident for svo-subdivide, come on top). For a step giving
// V vertices, E edges and F faces from E0 edges, the largest of
//   during the step:   28 V + 44 E + 4 F + 12 E0  (+ 16 V + 8 E0 with colours)
//   making the output: 28 V + 32 E + 16 F         (+ 16 V)
//   writing the PLY:   24 V + 25 F                (+ 19 V)
// counted from OpenMesh 9's TriMesh_ArrayKernelT, reserved once per step (vertex: outgoing
// halfedge 4 B, point 12 B, LoopT's new position 12 B; edge: two halfedges of 16 B, LoopT's edge
// point 12 B, whose old array is still held while reserve() moves it; face: halfedge 4 B), our
// colours (16 B) and edge ends (8 B), the output (12 B per position and per triangle) and the
// PLY bytes. Measured peaks are within a few percent under it (docs/BENCHMARKS.md, "Large
// inputs").
std::uint64_t estimateSubdivideBytes(std::uint64_t vertices, std::uint64_t edges, std::uint64_t faces,
                                     std::uint64_t previous_edges, bool colors);

struct SubdivideOptions {
  // Subdivide until the mesh has at least this many triangles (the fewest steps that reach it;
  // 0 steps when the input already has them). Used when `steps` < 0.
  std::uint64_t min_triangles = 0;
  // Exactly this many Loop steps instead (0..16); -1: as many as min_triangles needs.
  int steps = -1;
  // Refuse (OverBudget, before any subdivision) when the result would have more triangles, or
  // when the estimated peak memory (estimateSubdivideBytes over the steps) exceeds max_memory
  // bytes (0: no limit).
  std::uint64_t max_triangles = kSubdivideDefaultMaxTriangles;
  std::uint64_t max_memory = 0;
};

struct SubdivideStats {
  std::uint64_t input_vertices = 0;     // of the TriangleMesh given
  std::uint64_t input_triangles = 0;
  std::uint64_t welded_vertices = 0;    // vertices merged into an earlier one at the same position
  std::uint64_t dropped_faces = 0;      // collapsed by welding, third on an edge, or refused by OpenMesh
  std::uint64_t flipped_faces = 0;      // turned over to agree with their component
  std::uint64_t split_vertices = 0;     // non-manifold vertices split into one vertex per fan
  std::uint64_t dropped_vertices = 0;   // vertices no kept face uses
  std::uint64_t components = 0;         // edge-connected components of the mesh subdivided
  std::uint64_t boundary_edges = 0;     // of the mesh subdivided (0: closed)
  int euler_characteristic = 0;         // V - E + F of the mesh subdivided
  int max_valence = 0;
  int steps = 0;                        // Loop steps done
  std::uint64_t estimated_peak_bytes = 0;  // estimateSubdivideBytes, largest over the steps
  std::vector<std::string> warnings;    // each names the input and the reason
};

// The parts of an imported scene as one TriangleMesh: positions concatenated in part order;
// colours when any part has vertex colours or a material base colour other than white (vertex
// colour times the part's base colour, white where a part has neither). Textures are not
// sampled: each part with one adds a warning naming it to *warnings.
TriangleMesh flattenScene(const Scene& scene, std::vector<std::string>* warnings);

// Subdivides `in` with uniform Loop subdivision (OpenMesh's LoopT: the old vertices smoothed
// with Loop's valence weights, a new vertex on every edge with the 3/8, 1/8 mask; boundary
// edges and vertices with the cubic B-spline 1/2 and 1/8-6/8-1/8 rules). OpenMesh's halfedge
// mesh holds only manifold, consistently oriented meshes and refuses other faces, so `in` is
// first made one, each step in input order (docs/BENCHMARKS.md, "Large inputs", has what the
// assimp-testmodels meshes need):
//   1. vertices at bit-identical positions welded into the first (importers split vertices
//      where normals, texture coordinates or face colours differ; Loop needs the
//      connectivity), their colours averaged; triangles with two corners welded together and
//      repeats of an earlier face's corners dropped;
//   2. a face that would be the third on an edge (a non-manifold edge) dropped;
//   3. each edge-connected component oriented like the majority of its faces;
//   4. a vertex where fans of faces meet that share no edge there (a non-manifold vertex) split
//      into one vertex per fan;
//   5. faces OpenMesh still refuses (only a non-orientable component has any) dropped.
// Each fix-up adds a warning with its count. Vertices no kept face uses are dropped.
// Colours are interpolated linearly (a new vertex takes the mean of its edge's two ends; old
// vertices keep theirs), positions with Loop's masks. The output's first vertices are the
// kept input vertices in input order (then the copies of split ones), moved by the smoothing;
// each step appends one vertex per edge.
// `name` (the input file) prefixes messages. Errors (out left empty; stats filled as far as the
// work went):
//   InvalidArgument  steps outside -1..16, or steps < 0 with min_triangles == 0
//   InvalidInput     no triangles, an index >= the vertex count, a colour array of the wrong
//                    length, a non-finite position, or no face left after the fix-ups
//   OverBudget       the result would exceed max_triangles, or the peak memory estimate
//                    exceeds max_memory; both checked before the first step from the exact
//                    counts every step will have. Also out of memory.
//   Cancelled        progress->poll() returned false (polled before each step; a step itself,
//                    OpenMesh's, is not interruptible)
//   Internal         OpenMesh's subdivider failed or broke an invariant it is checked for
// `progress` may be null; it gets start("subdivide"), poll() and end().
Error subdivideLoop(const std::string& name, const TriangleMesh& in, const SubdivideOptions& options,
                    TriangleMesh* out, SubdivideStats* stats, Progress* progress = nullptr);

// Writes `mesh` as a binary little-endian PLY: per vertex float x, y, z and, when the mesh has
// colours, uchar red, green, blue (sRGB, rounded as svo-bake's levels round); per face a list
// of uchar count 3 and int indices. `comment` (one line, no newline) goes in a comment line when
// not empty. Byte-identical for the same mesh and comment. Atomic: written to a temporary file
// beside `path` and renamed; nothing is left at `path` on failure (IoError naming it).
Error writeMeshPly(const TriangleMesh& mesh, const std::string& path, const std::string& comment);

}  // namespace svo::bake
