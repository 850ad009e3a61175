// Mip levels from the leaves to the root. The contract is in svo/bake/levels.h.
#include <algorithm>
#include <cmath>
#include <string>

#include "svo/bake/levels.h"

namespace svo::bake {

Error buildLevels(std::vector<Leaf> leaves, std::uint32_t resolution, format::Tree* tree,
                  LevelCodes* codes, Progress* progress) {
  if (resolution == 0 || (resolution & (resolution - 1)) != 0 || resolution > kMaxResolution) {
    return Error::make(ErrorCode::InvalidArgument,
                       "resolution " + std::to_string(resolution) + " is not a power of two");
  }
  std::uint32_t n = 0;
  while ((1u << n) < resolution) ++n;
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

  // The current level in full precision (starts as the leaves themselves, moved in).
  std::vector<Leaf> cur = std::move(leaves);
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
  quantise(n);

  for (std::uint32_t l = n; l-- > 0;) {
    if (progress && !progress->poll(static_cast<float>(n - l) / static_cast<float>(n))) {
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
      double cs[3] = {0, 0, 0}, ns[3] = {0, 0, 0};
      for (; j < cur.size() && (cur[j].morton >> 3) == p; ++j) {
        mask = static_cast<std::uint8_t>(mask | (1u << (cur[j].morton & 7u)));
        for (int c = 0; c < 3; ++c) {
          cs[c] += cur[j].color[c];
          ns[c] += cur[j].normal[c];
        }
      }
      const double k = static_cast<double>(j - i);
      Leaf node;
      node.morton = p;
      for (int c = 0; c < 3; ++c) node.color[c] = static_cast<float>(cs[c] / k);
      const double len = std::sqrt(ns[0] * ns[0] + ns[1] * ns[1] + ns[2] * ns[2]);
      if (len / k >= 1e-6) {
        for (int c = 0; c < 3; ++c) node.normal[c] = static_cast<float>(ns[c] / len);
      } else {
        node.normal = cur[i].normal;  // first real child in slot order
      }
      next.push_back(node);
      masks.push_back(mask);
      i = j;
    }
    cur.swap(next);
    std::vector<Leaf>().swap(next);
    quantise(l);
  }
  return Error::ok();
}

}  // namespace svo::bake
