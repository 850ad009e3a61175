// Shared pieces of the format library: status names, the svo64 checksum, octahedral normals,
// the canonical fade-direction table and tree consistency checks.
#include "svo/format/format.h"
#include "format_internal.h"
#include "svo/format/slab.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace svo::format {

const char* statusName(Status s) {
  switch (s) {
    case Status::Ok: return "ok";
    case Status::IoError: return "io-error";
    case Status::Truncated: return "truncated";
    case Status::BadMagic: return "bad-magic";
    case Status::UnsupportedVersion: return "unsupported-version";
    case Status::BadHeader: return "bad-header";
    case Status::BadSectionTable: return "bad-section-table";
    case Status::SizeMismatch: return "size-mismatch";
    case Status::ChecksumMismatch: return "checksum-mismatch";
    case Status::BadLevelData: return "bad-level-data";
    case Status::NonZeroPadding: return "non-zero-padding";
    case Status::InvalidArgument: return "invalid-argument";
  }
  return "unknown";
}

namespace {
constexpr std::uint64_t kP1 = 0x9E3779B185EBCA87ull;
constexpr std::uint64_t kP2 = 0xC2B2AE3D27D4EB4Full;
inline std::uint64_t rotl(std::uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }
}  // namespace

std::uint64_t svo64(const void* data, std::size_t size) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  std::uint64_t h = 0x27D4EB2F165667C5ull ^ (static_cast<std::uint64_t>(size) * kP2);
  std::size_t i = 0;
  for (; i + 8 <= size; i += 8) h = rotl(h ^ detail::load64(p + i), 29) * kP1;
  if (i < size) {
    std::uint8_t tail[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    std::memcpy(tail, p + i, size - i);
    h = rotl(h ^ detail::load64(tail), 29) * kP1;
  }
  h ^= h >> 33;
  h *= kP2;
  h ^= h >> 29;
  return h;
}

namespace detail {

Svo64Stream::Svo64Stream(std::uint64_t size) : h_(0x27D4EB2F165667C5ull ^ (size * kP2)) {}

void Svo64Stream::update(const std::uint8_t* p, std::size_t n) {
  std::size_t i = 0;
  // tailBytes_ is always 0..7 (a full word is hashed at once); the mask says so to the
  // compiler too (GCC 12 at -O3 otherwise warns of a write past tail_).
  const unsigned t = tailBytes_ & 7u;
  if (t > 0) {  // complete the word a previous piece began
    const std::size_t take = std::min<std::size_t>(8u - t, n);
    std::memcpy(tail_ + t, p, take);
    i = take;
    if (t + take < 8) {
      tailBytes_ = t + static_cast<unsigned>(take);
      return;
    }
    h_ = rotl(h_ ^ load64(tail_), 29) * kP1;
  }
  for (; i + 8 <= n; i += 8) h_ = rotl(h_ ^ load64(p + i), 29) * kP1;
  const std::size_t rest = (n - i) & 7u;  // < 8 after the loop
  std::memcpy(tail_, p + i, rest);
  tailBytes_ = static_cast<unsigned>(rest);
}

std::uint64_t Svo64Stream::value() const {
  std::uint64_t h = h_;
  if (tailBytes_ > 0) {
    std::uint8_t last[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    std::memcpy(last, tail_, tailBytes_);
    h = rotl(h ^ load64(last), 29) * kP1;
  }
  h ^= h >> 33;
  h *= kP2;
  h ^= h >> 29;
  return h;
}

}  // namespace detail

std::uint16_t encodeNormalOct16(float x, float y, float z) {
  float len = std::fabs(x) + std::fabs(y) + std::fabs(z);
  if (!(len > 0.0f) || !std::isfinite(len)) {
    x = 0.0f; y = 0.0f; z = 1.0f; len = 1.0f;  // degenerate input: +z, documented in FORMAT.md
  }
  float u = x / len, v = y / len;
  if (z < 0.0f) {
    const float ou = u, ov = v;
    u = (1.0f - std::fabs(ov)) * (ou >= 0.0f ? 1.0f : -1.0f);
    v = (1.0f - std::fabs(ou)) * (ov >= 0.0f ? 1.0f : -1.0f);
  }
  auto q = [](float t) {
    float s = std::round((t * 0.5f + 0.5f) * 254.0f);
    if (s < 0.0f) s = 0.0f;
    if (s > 254.0f) s = 254.0f;
    return static_cast<std::uint16_t>(s);
  };
  return static_cast<std::uint16_t>(q(u) | (q(v) << 8));
}

const std::array<std::array<float, 4>, kDirectionSlots * kDirectionsPerSlot>& canonicalDirections() {
  static const auto table = [] {
    std::array<std::array<float, 4>, kDirectionSlots * kDirectionsPerSlot> t{};
    // Axis subsets in index order: x, y, z, xy, xz, yz, xyz.
    static const int subsets[7] = {1, 2, 4, 3, 5, 6, 7};
    for (unsigned slot = 0; slot < kDirectionSlots; ++slot) {
      float inward[3];
      for (unsigned a = 0; a < 3; ++a) inward[a] = ((slot >> a) & 1u) ? -1.0f : 1.0f;
      for (unsigned k = 0; k < 14; ++k) {
        const int sub = subsets[k % 7];
        const float sign = k < 7 ? 1.0f : -1.0f;
        auto& e = t[slot * kDirectionsPerSlot + k];
        for (unsigned a = 0; a < 3; ++a) e[a] = ((sub >> a) & 1) ? sign * inward[a] : 0.0f;
        e[3] = 0.0f;
      }
      t[slot * kDirectionsPerSlot + kFadeInPlace] = {0.0f, 0.0f, 0.0f, 0.0f};
    }
    return t;
  }();
  return table;
}

NodeIds::NodeIds(const std::uint64_t* counts, std::uint32_t levels) {
  for (std::uint32_t l = 0; l < levels && l < kMaxLevels; ++l) {
    if (counts[l] > kMaxNodesPerLevel || start_[l] - 1 + counts[l] > kMaxTotalNodes) break;
    start_[l + 1] = start_[l] + counts[l];
    levels_ = l + 1;
  }
}

std::string nodeLimitError(std::uint32_t level, std::uint64_t nodes, std::uint64_t above) {
  if (nodes > kMaxNodesPerLevel)
    return "level " + std::to_string(level) + " has " + std::to_string(nodes) + " nodes, more than the format's " +
           std::to_string(kMaxNodesPerLevel) + " per level";
  if (above > kMaxTotalNodes || nodes > kMaxTotalNodes - above)
    return "levels 0.." + std::to_string(level) + " hold " + std::to_string(above + nodes) +
           " nodes, more than the format's " + std::to_string(kMaxTotalNodes) + " in one file (node ids are 32 bits)";
  return {};
}

std::string nodeLimitError(const std::vector<std::uint64_t>& counts) {
  std::uint64_t above = 0;
  for (std::size_t l = 0; l < counts.size(); ++l) {
    std::string e = nodeLimitError(static_cast<std::uint32_t>(l), counts[l], above);
    if (!e.empty()) return e;
    above += counts[l];
  }
  return {};
}

namespace {
Error fail(Status s, std::string m) { return Error{s, std::move(m)}; }
bool finite3(const float v[3]) { return std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]); }
}  // namespace

Error checkTree(const Tree& t) {
  if (t.resolution == 0 || (t.resolution & (t.resolution - 1)) != 0 || t.resolution > (1u << (kMaxLevels - 1)))
    return fail(Status::InvalidArgument, "resolution " + std::to_string(t.resolution) +
                                             " is not a power of two between 1 and 65536");
  const std::uint32_t levels = detail::log2u(t.resolution) + 1;
  if (t.levels.size() != levels)
    return fail(Status::InvalidArgument, "resolution " + std::to_string(t.resolution) + " needs " +
                                             std::to_string(levels) + " levels, tree has " +
                                             std::to_string(t.levels.size()));
  if ((t.flags & ~kKnownFlags) != 0) return fail(Status::InvalidArgument, "unknown flags");
  if (!finite3(t.bounds_min) || !finite3(t.bounds_max) || !finite3(t.grid_origin) ||
      !std::isfinite(t.voxel_size) || !(t.voxel_size > 0.0f))
    return fail(Status::InvalidArgument, "bounds, grid origin and voxel size must be finite, voxel size > 0");
  const bool shaped = !t.levels.front().slabs.empty();
  std::uint64_t above = 0;  // nodes of the levels before l
  for (std::uint32_t l = 0; l < levels; ++l) {
    const LevelData& d = t.levels[l];
    const std::size_t n = d.nodeCount();
    const std::string at = "level " + std::to_string(l) + ": ";
    if (n == 0) return fail(Status::InvalidArgument, at + "no nodes (an empty tree cannot be written)");
    if (l == 0 && n != 1) return fail(Status::InvalidArgument, at + "the root level must have exactly one node");
    const std::string limit = nodeLimitError(l, n, above);
    if (!limit.empty()) return fail(Status::InvalidArgument, limit);
    above += n;
    if (d.colors.size() != 3 * n) return fail(Status::InvalidArgument, at + "colors must hold 3 bytes per node");
    if (shaped && d.slabs.size() != n)
      return fail(Status::InvalidArgument, at + "slabs hold " + std::to_string(d.slabs.size()) + " bytes, " +
                                               std::to_string(n) + " expected (one per node, on every level or none)");
    if (!shaped && !d.slabs.empty())
      return fail(Status::InvalidArgument, at + "has slabs but level 0 has none (slabs go on every level or none)");
    for (std::size_t i = 0; i < d.slabs.size(); ++i)
      if (!isCanonicalSlab(d.slabs[i]))
        return fail(Status::InvalidArgument, at + "slab of node " + std::to_string(i) + " is not canonical (whole cube with a non-zero offset)");
    const bool leaf = l + 1 == levels;
    if (leaf) {
      if (!d.masks.empty() || !d.fade.empty())
        return fail(Status::InvalidArgument, at + "the leaf level has no masks or fade indices");
      continue;
    }
    if (d.masks.size() != n) return fail(Status::InvalidArgument, at + "masks must hold one byte per node");
    std::uint64_t children = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (d.masks[i] == 0)
        return fail(Status::InvalidArgument, at + "node " + std::to_string(i) + " has no children");
      children += static_cast<std::uint64_t>(detail::popcount8(d.masks[i]));
    }
    if (children != t.levels[l + 1].nodeCount())
      return fail(Status::InvalidArgument, at + "masks name " + std::to_string(children) +
                                               " children, next level has " +
                                               std::to_string(t.levels[l + 1].nodeCount()));
    if (!d.fade.empty() && d.fade.size() != 8 * n - children)
      return fail(Status::InvalidArgument, at + "fade must be empty (the mask rule) or hold one entry per redundant slot (" +
                                               std::to_string(8 * n - children) + ")");
    for (std::uint8_t f : d.fade)
      if (f >= kDirectionsPerSlot) return fail(Status::InvalidArgument, at + "fade index out of the table");
  }
  return {};
}

bool hasOwnFadeValues(const Tree& t) {
  for (const LevelData& d : t.levels) {
    if (d.fade.empty()) continue;
    std::size_t k = 0;
    for (std::size_t i = 0; i < d.masks.size(); ++i)
      for (unsigned slot = 0; slot < 8; ++slot)
        if (!(d.masks[i] & (1u << slot)) && d.fade[k++] != maskFadeIndex(d.masks[i], slot)) return true;
  }
  return false;
}

}  // namespace svo::format
