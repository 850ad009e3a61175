// Mip levels from the leaves to the root. The contract is in svo/bake/levels.h.
#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "svo/bake/levels.h"

namespace svo::bake {
namespace {

// The parent-normal rule (levels.h, docs/BAKE.md "Levels"): the plain normalised mean of the
// children's unit normals, unless the children face opposite ways; then the mean of the largest
// set of children whose normals are pairwise within 90 degrees, so that the parent takes one
// side's normal instead of a sideways one that no child has.
struct NormalRule {
  bool disagreeing = false;  // two children's normals more than 90 degrees apart
  bool clustered = false;    // the normal is the mean of a cluster, not of every child
};

// A mean shorter than this (|sum| / count) counts as "short": two equal groups more than 120
// degrees apart, e.g. the two faces of a thin plate or crack, or a 60-degree knife edge.
constexpr double kShortMean = 0.5;

NormalRule parentNormal(const Leaf* kids, std::size_t count, std::array<float, 3>* out) {
  NormalRule r;
  double ns[3] = {0, 0, 0};
  for (std::size_t j = 0; j < count; ++j)
    for (int c = 0; c < 3; ++c) ns[c] += kids[j].normal[c];
  // bad[j]: the children whose normals are more than 90 degrees from child j's.
  unsigned bad[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  double dots[8][8] = {};
  bool outlier = false;
  for (std::size_t j = 0; j < count; ++j) {
    const auto& a = kids[j].normal;
    outlier = outlier || double(a[0]) * ns[0] + double(a[1]) * ns[1] + double(a[2]) * ns[2] < 0;
    for (std::size_t m = j + 1; m < count; ++m) {
      const auto& b = kids[m].normal;
      dots[j][m] = double(a[0]) * b[0] + double(a[1]) * b[1] + double(a[2]) * b[2];
      if (dots[j][m] < 0) {
        bad[j] |= 1u << m;
        bad[m] |= 1u << j;
        r.disagreeing = true;
      }
    }
  }
  const double len = std::sqrt(ns[0] * ns[0] + ns[1] * ns[1] + ns[2] * ns[2]);
  if (r.disagreeing && (len < kShortMean * static_cast<double>(count) || outlier)) {
    // The largest pairwise-coherent subset (at most 255 subsets of 8 children); ties go to the
    // larger sum of its pairwise dot products (the longer mean: |sum|^2 = size + 2 x that sum,
    // but exactly 0 for every single child, where lengths would differ by rounding), exact
    // ties to the first subset in bit order.
    int bestCount = 0;
    unsigned best = 0;
    double bestScore = -1;
    for (unsigned s = 1; s < (1u << count); ++s) {
      const int k = __builtin_popcount(s);
      if (k < bestCount) continue;
      bool coherent = true;
      double score = 0;
      for (std::size_t j = 0; j < count && coherent; ++j) {
        if (!((s >> j) & 1u)) continue;
        coherent = !(bad[j] & s);
        for (std::size_t m = j + 1; m < count; ++m)
          if ((s >> m) & 1u) score += dots[j][m];
      }
      if (coherent && (k > bestCount || score > bestScore)) {
        bestCount = k;
        best = s;
        bestScore = score;
      }
    }
    // Some child disagrees with another, so the best set leaves at least one out, and its sum
    // is not zero (pairwise non-negative dot products of unit vectors).
    double bs[3] = {0, 0, 0};
    for (std::size_t j = 0; j < count; ++j)
      if ((best >> j) & 1u)
        for (int c = 0; c < 3; ++c) bs[c] += kids[j].normal[c];
    const double bl = std::sqrt(bs[0] * bs[0] + bs[1] * bs[1] + bs[2] * bs[2]);
    r.clustered = true;
    for (int c = 0; c < 3; ++c) (*out)[c] = static_cast<float>(bs[c] / bl);
    return r;
  }
  // The plain mean: never zero here (without a disagreeing pair |sum|^2 >= count, and with one
  // the mean is at least kShortMean long).
  for (int c = 0; c < 3; ++c) (*out)[c] = static_cast<float>(ns[c] / len);
  return r;
}

// Levels `from` (the nodes in `cur`, sorted by code) up to `to`: the loop of buildLevels, shared
// with the bricked bake's two halves (a brick's levels down to its root; the levels above the
// bricks' roots), so every parent is computed by the same operations on the same values.
// quantiseFrom: also write level `from`'s colours and normals (false: they are in the tree
// already, only its codes are set). top (may be null) receives level `to` in full precision.
Error buildRange(std::vector<Leaf> cur, std::uint32_t from, std::uint32_t to, bool quantiseFrom,
                 format::Tree* tree, LevelCodes* codes, Progress* progress,
                 std::vector<LevelNormalStats>* normalStats, std::vector<Leaf>* top) {
  auto quantise = [&](std::uint32_t l) {
    format::LevelData& ld = tree->levels[l];
    std::vector<std::uint64_t>& lc = (*codes)[l];
    const std::size_t count = cur.size();
    lc.resize(count);
    ld.colors.resize(3 * count);
    ld.normals.resize(count);
    for (std::size_t i = 0; i < count; ++i) {
      lc[i] = cur[i].morton;
      for (int c = 0; c < 3; ++c) ld.colors[3 * i + c] = geom::linearToSrgb8(cur[i].color[c]);
      ld.normals[i] = format::encodeNormalOct16(cur[i].normal[0], cur[i].normal[1], cur[i].normal[2]);
    }
  };
  if (quantiseFrom) {
    quantise(from);
  } else {
    std::vector<std::uint64_t>& lc = (*codes)[from];
    lc.resize(cur.size());
    for (std::size_t i = 0; i < cur.size(); ++i) lc[i] = cur[i].morton;
  }

  for (std::uint32_t l = from; l-- > to;) {
    if (progress && !progress->poll(static_cast<float>(from - l) / static_cast<float>(from - to))) {
      return Error::make(ErrorCode::Cancelled, "level building cancelled");
    }
    std::vector<Leaf> next;
    next.reserve(cur.size() / 2 + 1);
    std::vector<std::uint8_t>& masks = tree->levels[l].masks;
    masks.reserve(cur.size() / 2 + 1);
    for (std::size_t i = 0; i < cur.size();) {
      const std::uint64_t p = cur[i].morton >> 3;
      std::size_t j = i;
      std::uint8_t mask = 0;
      double cs[3] = {0, 0, 0};
      for (; j < cur.size() && (cur[j].morton >> 3) == p; ++j) {
        mask = static_cast<std::uint8_t>(mask | (1u << (cur[j].morton & 7u)));
        for (int c = 0; c < 3; ++c) cs[c] += cur[j].color[c];
      }
      const double k = static_cast<double>(j - i);
      Leaf node;
      node.morton = p;
      for (int c = 0; c < 3; ++c) node.color[c] = static_cast<float>(cs[c] / k);
      const NormalRule rule = parentNormal(&cur[i], j - i, &node.normal);
      if (normalStats) {
        (*normalStats)[l].disagreeing += rule.disagreeing;
        (*normalStats)[l].clustered += rule.clustered;
      }
      next.push_back(node);
      masks.push_back(mask);
      i = j;
    }
    cur.swap(next);
    std::vector<Leaf>().swap(next);
    quantise(l);
  }
  if (top) *top = std::move(cur);
  return Error::ok();
}

std::uint32_t levelOf(std::uint32_t resolution) {
  std::uint32_t n = 0;
  while ((1u << n) < resolution) ++n;
  return n;
}

bool validResolution(std::uint32_t resolution) {
  return resolution != 0 && (resolution & (resolution - 1)) == 0 && resolution <= kMaxResolution;
}

}  // namespace

Error buildLevels(std::vector<Leaf> leaves, std::uint32_t resolution, format::Tree* tree,
                  LevelCodes* codes, Progress* progress, std::vector<LevelNormalStats>* normalStats,
                  std::uint32_t topLevel, std::vector<Leaf>* top) {
  if (!validResolution(resolution)) {
    return Error::make(ErrorCode::InvalidArgument,
                       "resolution " + std::to_string(resolution) + " is not a power of two");
  }
  const std::uint32_t n = levelOf(resolution);
  if (topLevel > n) {
    return Error::make(ErrorCode::InvalidArgument, "top level " + std::to_string(topLevel) +
                                                       " is below the leaves' level " + std::to_string(n));
  }
  const std::uint64_t cells = static_cast<std::uint64_t>(resolution) * resolution * resolution;
  for (std::size_t i = 0; i < leaves.size(); ++i) {
    if (leaves[i].morton >= cells || (i > 0 && leaves[i].morton <= leaves[i - 1].morton)) {
      return Error::make(ErrorCode::InvalidArgument,
                         "leaf " + std::to_string(i) + " is out of the grid or out of order");
    }
  }
  if (leaves.empty()) {
    return Error::make(ErrorCode::InvalidArgument, "no leaf voxels to build levels from");
  }
  if (leaves.size() > format::kMaxNodesPerLevel) {
    return Error::make(ErrorCode::OverBudget,
                       std::to_string(leaves.size()) + " leaf voxels exceed the format's " +
                           std::to_string(format::kMaxNodesPerLevel) + " nodes per level");
  }
  if (progress) progress->start("levels");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};

  tree->resolution = resolution;
  tree->levels.assign(n + 1, format::LevelData{});
  codes->assign(n + 1, {});
  if (normalStats) normalStats->assign(n + 1, LevelNormalStats{});
  // The current level in full precision (starts as the leaves themselves, moved in).
  if (Error e = buildRange(std::move(leaves), n, topLevel, true, tree, codes, progress, normalStats, top)) return e;
  // The leaves alone fit, but the levels above add about a third (a surface) to the file's
  // total, which node ids bound too.
  std::vector<std::uint64_t> counts;
  for (const format::LevelData& d : tree->levels) counts.push_back(d.nodeCount());
  const std::string limit = format::nodeLimitError(counts);
  if (!limit.empty()) return Error::make(ErrorCode::OverBudget, limit);
  return Error::ok();
}

Error buildUpperLevels(std::vector<Leaf> nodes, std::uint32_t level, format::Tree* tree, LevelCodes* codes,
                       Progress* progress, std::vector<LevelNormalStats>* normalStats) {
  if (!validResolution(tree->resolution) || level > levelOf(tree->resolution) ||
      tree->levels.size() != levelOf(tree->resolution) + 1 || codes->size() != tree->levels.size() ||
      (normalStats && normalStats->size() != tree->levels.size())) {
    return Error::make(ErrorCode::InvalidArgument, "tree, codes and level do not match");
  }
  const std::uint64_t limit = std::uint64_t{1} << (3 * level);
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    if (nodes[i].morton >= limit || (i > 0 && nodes[i].morton <= nodes[i - 1].morton)) {
      return Error::make(ErrorCode::InvalidArgument,
                         "node " + std::to_string(i) + " of level " + std::to_string(level) +
                             " is out of the level or out of order");
    }
  }
  if (nodes.empty() || nodes.size() != tree->levels[level].nodeCount()) {
    return Error::make(ErrorCode::InvalidArgument, "level " + std::to_string(level) +
                                                       ": the nodes do not match the tree");
  }
  if (progress) progress->start("levels");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};
  return buildRange(std::move(nodes), level, 0, false, tree, codes, progress, normalStats, nullptr);
}

}  // namespace svo::bake
