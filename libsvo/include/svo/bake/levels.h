// svo/bake/levels.h
// Brief: mip levels from the leaf voxels up to the root, and the fade directions of the
// redundant nodes, written into a svo::format::Tree.
//
// Levels: level N = log2(resolution) holds the leaves; level l < N holds the parents of level
// l+1 (the node at integer coordinates (x,y,z) on level l covers the cells (2x..2x+1, ...) of
// level l+1); level 0 is the root. A parent exists where at least one child exists. Nodes of a
// level are in Morton order (code x | y<<1 | z<<2, bit-interleaved): the order format.h
// requires, and child slot k of a parent is the child's code & 7.
//   colour: mean of the real children's colours in linear RGB, computed from the children's
//           full-precision linear values (not from their sRGB8 bytes); stored as sRGB8
//           (rounded to nearest).
//   normal: the normalised mean of the real children's unit normals, unless two children's
//           normals are more than 90 degrees apart (dot < 0) and either the mean is short
//           (|sum| < 0.5 x count) or some child is more than 90 degrees from it: then the
//           normalised mean of the largest set of children whose normals are pairwise within 90
//           degrees (ties: the larger sum of its pairwise dot products, i.e. the longer mean,
//           then the first set in bit order of the slots). So
//           the two faces of a thin plate or crack give one face's normal, not a sideways one
//           that no child has. Computed from the children's full-precision normals; stored with
//           format::encodeNormalOct16.
//
// Redundant nodes and fade directions: every missing child slot c of a level-l node (l < N) is
// a redundant node; LevelData::fade of level l holds one value per redundant slot, in node
// order then ascending slot order. The value is the index into format::canonicalDirections():
// with inward signs s_a = (c_a ? -1 : +1), candidates in index order
//   0..6   the siblings at offsets +x, +y, +z, xy, xz, yz, xyz (signs s): the first whose slot is
//          a real child of the same node;
//   7..13  if none: the same offsets with signs -s, i.e. the level-(l+1) cells just outside the
//          parent: the first that is a real node at level l+1 (cells outside the grid are not);
//   14     if none: in place.
// Face before edge before corner, ties by that index order: the nearest real neighbour, siblings
// first, the paper's rule (section 7.2) with a deterministic tie-break.
#pragma once

#include <cstdint>
#include <vector>

#include "svo/bake/error.h"
#include "svo/bake/progress.h"
#include "svo/bake/voxelize.h"
#include "svo/format/format.h"

namespace svo::bake {

// Morton codes of the real nodes of every level, root first (codes[l] sorted ascending).
using LevelCodes = std::vector<std::vector<std::uint64_t>>;

// Per level, what the normal rule saw (root first; the leaf level's counters are 0).
struct LevelNormalStats {
  std::uint64_t disagreeing = 0;  // nodes with two real children's normals > 90 degrees apart
  std::uint64_t clustered = 0;    // nodes whose normal is a cluster's mean, not every child's
};

// Fills tree->levels (masks, colors, normals; fade left empty) and tree->resolution from
// `leaves` (sorted by Morton code, unique, codes < resolution^3; taken by value so that a caller
// can move its vector in and the memory is released level by level). `codes` receives every level's
// Morton codes (needed by computeFadeDirections). progress: start("levels"), poll, end().
// normalStats (may be null) receives one LevelNormalStats per level.
// Errors: InvalidArgument (unsorted or out-of-range leaves, bad resolution), OverBudget (a level
// with more than format::kMaxNodesPerLevel nodes, or more than format::kMaxTotalNodes in all:
// format::nodeLimitError's message), Cancelled.
// topLevel > 0 stops at that level (levels above it stay empty, as do their codes): the bricked
// bake (svo/bake/brick.h) builds one brick's subtree so; `top` (may be null) then receives that
// level's nodes in full precision, what the levels above are computed from.
Error buildLevels(std::vector<Leaf> leaves, std::uint32_t resolution, format::Tree* tree,
                  LevelCodes* codes, Progress* progress,
                  std::vector<LevelNormalStats>* normalStats = nullptr, std::uint32_t topLevel = 0,
                  std::vector<Leaf>* top = nullptr);

// The levels above `level` of a tree whose levels level..N are set (tree->resolution,
// tree->levels sized N+1, `codes` and normalStats sized N+1): `nodes` are level `level`'s nodes
// in full precision (sorted by code, the same count as the tree's level), from which levels
// level-1..0 (masks, colours, normals) and codes[0..level] are computed exactly as buildLevels
// computes them. normalStats (may be null) is added to. Errors: InvalidArgument, Cancelled.
Error buildUpperLevels(std::vector<Leaf> nodes, std::uint32_t level, format::Tree* tree, LevelCodes* codes,
                       Progress* progress, std::vector<LevelNormalStats>* normalStats = nullptr);

// Fills LevelData::fade of every non-leaf level of `tree` (see the top of this file), using
// `codes` from buildLevels. Deterministic for any thread count (runs on the caller's TBB arena).
// progress: start("redundant nodes"), poll, end(). Errors: InvalidArgument, Cancelled.
// endLevel (default: all) limits the work to levels < endLevel; codes of deeper levels than
// endLevel are then not read (the bricked bake's levels above its bricks).
Error computeFadeDirections(const LevelCodes& codes, format::Tree* tree, Progress* progress,
                            std::size_t endLevel = ~std::size_t{0});

// The fade index of missing slot `slot` of the node with Morton code `parentCode` on level
// `level`, whose child mask is `mask`; `childCodes` = sorted codes of level level+1.
std::uint8_t fadeDirection(std::uint32_t level, std::uint64_t parentCode, std::uint8_t mask,
                           unsigned slot, const std::vector<std::uint64_t>& childCodes);

}  // namespace svo::bake
