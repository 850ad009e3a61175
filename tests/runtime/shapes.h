// tests/runtime/shapes.h
// Brief: a test-only voxelizer of analytic shapes straight into a format::Tree, so runtime tests
// do not depend on the bake library. Leaves are the cells a shape's predicate accepts; a parent's
// colour is the rounded mean of its children's sRGB bytes and its normal the renormalised mean
// of theirs; each redundant slot fades toward the first real node in the canonical table's
// index order (sibling face, edge, corner, then the neighbouring parents' children; the same
// rule as libsvo's fadeDirection), in place only if none exists.
#pragma once

#include "svo/format/format.h"
#include "svo/runtime/object.h"

#include <array>
#include <cstdint>
#include <functional>
#include <glm/vec3.hpp>
#include <string>

namespace svo::test {

struct LeafSample {
  bool occupied = false;
  std::array<std::uint8_t, 3> color{};
  std::array<float, 3> normal{0.0f, 0.0f, 1.0f};
};

// `sample(cellMin, cellMax)` in world units decides each leaf cell of a resolution^3 grid
// placed at `origin` with cells of `voxel` world units.
using LeafFn = std::function<LeafSample(const std::array<float, 3>& lo, const std::array<float, 3>& hi)>;
format::Tree voxelize(std::uint32_t resolution, const std::array<float, 3>& origin, float voxel,
                      const LeafFn& sample);

// Shapes in the unit cube [-1,1]^3 (origin -1, voxel 2/resolution), coloured with a smooth
// pattern so that parent and child colours differ.
format::Tree sphereShell(std::uint32_t resolution, float radius = 0.8f);  // surface cells only
format::Tree solidBox(std::uint32_t resolution, const std::array<float, 3>& half = {0.55f, 0.4f, 0.3f});
// A plate of thickness about one leaf cell, tilted about x and y, with open edges and a hole:
// the shape where shrinking redundant nodes about their centres detaches fragments.
format::Tree tiltedPlate(std::uint32_t resolution);

// A sphere shell (surface cells, as sphereShell) of `radius` in one colour, open when
// openAbove < radius: the cells whose centre has z > openAbove are left out, a hole facing +z
// through which the inside shows. Normals radial, outward for normalSign = +1, inward for -1.
format::Tree plainShell(std::uint32_t resolution, float openAbove, float normalSign = 1.0f,
                        std::array<std::uint8_t, 3> color = {255, 255, 255}, float radius = 0.8f);

// A rolling heightfield z = h(x, y) over the whole square [-1,1]^2 (amplitude about 0.2, two
// scales of waves): the cells whose z range meets h's range over the cell's footprint, normals
// from the gradient. A ground to walk over for view-dependent LOD (test_node_lod.cpp).
format::Tree heightfield(std::uint32_t resolution);

// An analytic surface for addSlabs: its closest point to x, and a signed function (< 0 inside).
struct Surface {
  std::function<glm::dvec3(const glm::dvec3&)> closest;
  std::function<double(const glm::dvec3&)> side;
};
// Fills every node's slab (format 1.1, svo/format/slab.h) from `surface`: 8^3 sample points of
// the cell moved to the surface's closest point, those that land in the cell, and the surface's
// crossings of the cell's 12 edges (the corners of a planar patch), measured along the node's
// decoded normal (encodeSlab of their range); the whole cube where none lands. Near enough for
// the tracers' tests (the bake computes conservative ranges from the triangles).
void addSlabs(format::Tree* tree, const Surface& surface);

// Serializes (format 1.2, or with `layout` Stored the 1.0/1.1 layout of stored fade indices),
// parses and fully validates; fails the current test on error.
runtime::SvoObject toObject(const format::Tree& tree, const std::string& name = "shape",
                            format::FadeLayout layout = format::FadeLayout::Auto);

// The tree a (fully validated) view holds: counts, masks, colours, normals, slabs, the stored
// fade values of a 1.0/1.1 file (none for 1.2), header fields and metadata: serialize gives a
// 1.2 view's bytes again, and with FadeLayout::Stored a 1.0/1.1 view's.
format::Tree treeOf(const format::View& view);

}  // namespace svo::test
