// svo/bake/shape.h
// Brief: the per-node slab of format 1.1 (svo/format/slab.h, issue 17): which part of each
// node's cube the surface occupies, along the node's own stored normal, computed by the bake
// and written as LevelData::slabs.
//
// Finest level: for a leaf with cell centre c (grid units, edge 1) and n =
// format::decodeNormalOct16 of the normal the tree stores for it, every scene triangle that
// overlaps the closed cell box is clipped to the box (Sutherland-Hodgman, box grown by
// kOverlapEpsilon) and each vertex v of the clipped polygon gives d = dot(v - c, n). [dmin, dmax]
// over all of them, rounded outward to float, is encoded by format::encodeSlab (the thinnest
// slab holding it; kSlabFull when none of half thickness <= 1/2 does). The surface inside the
// cell is the union of those convex polygons, so the decoded slab holds all of it (to float
// rounding, < 1e-6 cell).
// Coarser levels: from the children's shapes, not the triangles: the vertices of each child's
// cube ∩ slab (slabPolytopeVertices) projected on the parent's own decoded normal, relative to
// the parent's centre in parent cells, encodeSlab. So every node's shape contains its children's
// shapes (nested: drawing a parent never uncovers what its children cover, and it holds the
// surface because they do). Building parents from the triangles directly was measured as well
// (2CylinderEngine at 256^3, docs/BAKE.md "Shape"): tighter parents (level 7: 3647 whole-cube
// fallbacks of 75871 nodes against 5839) for 0.33 s more, but not nested; nesting was kept.
// A leaf no triangle reaches after clipping (none in a surface bake) is the whole cube: kSlabFull,
// counted as a fallback; so is a parent whose children's shapes are too wide along its normal.
// Deterministic: each (triangle, leaf) pair contributes the same doubles whatever thread runs
// it, min/max do not depend on the order, and each parent is computed from its children alone.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/levels.h"
#include "svo/bake/progress.h"
#include "svo/bake/scene.h"
#include "svo/bake/voxelize.h"
#include "svo/format/format.h"

namespace svo::bake {

struct ShapeStats {
  // Per level, root first: nodes whose byte is kSlabFull (too wide for h <= 1/2, or no
  // triangle), and a histogram of the half-thickness code hq (0..7) of every node.
  std::vector<std::uint64_t> full;
  std::vector<std::array<std::uint64_t, 8>> half_codes;
  std::uint64_t pairs = 0;  // (triangle, node) pairs clipped, all levels
};

// Fills LevelData::slabs of every level of `tree` (normals must be set: the slabs follow the
// stored normals) from the scene's triangles on `grid` (the grid the tree was baked on; `codes`
// from buildLevels). Runs on the caller's TBB arena. progress: start("shape"), poll, end().
// Errors: InvalidArgument (codes or grid do not match the tree), Cancelled.
// regionLo/regionHi (cells, inclusive, both or neither): the tree's leaves all lie in that box (a
// brick of the bricked bake); triangles are walked only over it, with the same result.
Error computeShapes(const Scene& scene, const GridSpec& grid, const LevelCodes& codes,
                    format::Tree* tree, ShapeStats* stats, Progress* progress,
                    const std::uint32_t* regionLo = nullptr, const std::uint32_t* regionHi = nullptr);

// The coarser half of computeShapes alone: the slabs of levels fromLevel-1 .. 0 from level
// fromLevel's (set, with its normals and codes; codes[0..fromLevel] must match the tree). The
// bricked bake (svo/bake/brick.h) computes the levels above its bricks' roots so. `stats` (sized
// like the tree's levels) is added to. Errors: InvalidArgument, Cancelled.
Error computeParentShapes(const LevelCodes& codes, format::Tree* tree, std::uint32_t fromLevel, ShapeStats* stats,
                          Progress* progress);

namespace geom {
// Clips triangle (a, b, c) to the closed box [lo, hi] (per axis). Writes the polygon's vertices
// (at most 9) to out and returns their count; 0 when the triangle misses the box.
int clipTriangleToBox(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& lo, const Vec3d& hi,
                      Vec3d out[9]);

// The vertices of cube ∩ slab for a node of centre `centre` and edge `size` with normal n
// (unit) and slab byte `slab` (the cube's 8 corners for kSlabFull): corners inside the slab plus
// the points where the cube's edges cross its two planes. Appends to *out (at most 8 + 24). An
// empty result means the decoded slab misses the cube (impossible for encodeSlab's offsets).
void slabPolytopeVertices(const Vec3d& centre, double size, const std::array<float, 3>& n, std::uint8_t slab,
                          std::vector<Vec3d>* out);
}  // namespace geom

}  // namespace svo::bake
