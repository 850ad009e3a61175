// Fade directions of the redundant nodes. The rule is in svo/bake/levels.h.
#include <algorithm>
#include <atomic>
#include <string>

#include <tbb/parallel_for.h>

#include "svo/bake/levels.h"

namespace svo::bake {
namespace {
// Axis subsets in the direction table's index order: x, y, z, xy, xz, yz, xyz.
constexpr unsigned kSubsets[7] = {1, 2, 4, 3, 5, 6, 7};
}  // namespace

std::uint8_t fadeDirection(std::uint32_t level, std::uint64_t parentCode, std::uint8_t mask,
                           unsigned slot, const std::vector<std::uint64_t>& childCodes) {
  for (unsigned k = 0; k < 7; ++k) {
    if (mask & (1u << (slot ^ kSubsets[k]))) return static_cast<std::uint8_t>(k);
  }
  std::uint32_t px, py, pz;
  geom::mortonDecode(parentCode, &px, &py, &pz);
  const std::int64_t size = std::int64_t{1} << (level + 1);  // cells per axis at the child level
  const std::int64_t cx = 2 * std::int64_t{px} + (slot & 1u);
  const std::int64_t cy = 2 * std::int64_t{py} + ((slot >> 1) & 1u);
  const std::int64_t cz = 2 * std::int64_t{pz} + ((slot >> 2) & 1u);
  for (unsigned k = 0; k < 7; ++k) {
    const unsigned sub = kSubsets[k];
    // Outward (-s): +1 where the slot bit is 1, -1 where it is 0.
    const std::int64_t x = cx + ((sub & 1u) ? ((slot & 1u) ? 1 : -1) : 0);
    const std::int64_t y = cy + ((sub & 2u) ? ((slot & 2u) ? 1 : -1) : 0);
    const std::int64_t z = cz + ((sub & 4u) ? ((slot & 4u) ? 1 : -1) : 0);
    if (x < 0 || y < 0 || z < 0 || x >= size || y >= size || z >= size) continue;
    const std::uint64_t code = geom::mortonEncode(static_cast<std::uint32_t>(x),
                                                  static_cast<std::uint32_t>(y),
                                                  static_cast<std::uint32_t>(z));
    if (std::binary_search(childCodes.begin(), childCodes.end(), code)) {
      return static_cast<std::uint8_t>(7 + k);
    }
  }
  return format::kFadeInPlace;
}

Error computeFadeDirections(const LevelCodes& codes, format::Tree* tree, Progress* progress,
                            std::size_t endLevel) {
  if (codes.size() != tree->levels.size() || codes.empty()) {
    return Error::make(ErrorCode::InvalidArgument, "level codes do not match the tree");
  }
  if (progress) progress->start("redundant nodes");
  struct EndGuard {
    Progress* p;
    ~EndGuard() {
      if (p) p->end();
    }
  } guard{progress};
  const std::size_t levelCount = codes.size();
  for (std::size_t l = 0; l + 1 < levelCount && l < endLevel; ++l) {
    format::LevelData& ld = tree->levels[l];
    const std::vector<std::uint64_t>& nodes = codes[l];
    const std::vector<std::uint64_t>& child = codes[l + 1];
    if (ld.masks.size() != nodes.size()) {
      return Error::make(ErrorCode::InvalidArgument,
                         "level " + std::to_string(l) + ": mask count differs from node count");
    }
    // Offsets of each node's first redundant slot.
    std::vector<std::uint64_t> offset(nodes.size() + 1, 0);
    for (std::size_t i = 0; i < nodes.size(); ++i) {
      offset[i + 1] = offset[i] + 8u - static_cast<unsigned>(__builtin_popcount(ld.masks[i]));
    }
    ld.fade.assign(offset.back(), format::kFadeInPlace);
    std::atomic<bool> stop{false};
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nodes.size(), 2048),
                      [&](const tbb::blocked_range<std::size_t>& r) {
      if (stop.load(std::memory_order_relaxed)) return;
      if (progress && !progress->poll((static_cast<float>(l) +
                                       static_cast<float>(r.begin()) /
                                           static_cast<float>(nodes.size())) /
                                      static_cast<float>(levelCount - 1))) {
        stop = true;
        return;
      }
      for (std::size_t i = r.begin(); i < r.end(); ++i) {
        std::uint64_t o = offset[i];
        const std::uint8_t mask = ld.masks[i];
        for (unsigned slot = 0; slot < 8; ++slot) {
          if (mask & (1u << slot)) continue;
          ld.fade[o++] = fadeDirection(static_cast<std::uint32_t>(l), nodes[i], mask, slot, child);
        }
      }
    });
    if (stop || (progress && progress->cancelled())) {
      return Error::make(ErrorCode::Cancelled, "fade direction computation cancelled");
    }
  }
  return Error::ok();
}

}  // namespace svo::bake
