// Test helper: builds a format::Tree from a set of leaf cells, with parent colours the mean of
// the children (in sRGB byte space: the format does not care) and fade indices chosen by the
// sibling rule of format.h. Used only by the format tests; the real builder lives in libsvo.
#pragma once

#include "svo/format/format.h"

#include <algorithm>
#include <array>
#include <cstdint>
#include <map>
#include <random>
#include <vector>

namespace svo::test {

inline std::uint64_t morton3(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  std::uint64_t m = 0;
  for (unsigned b = 0; b < 21; ++b) {
    m |= static_cast<std::uint64_t>((x >> b) & 1u) << (3 * b);
    m |= static_cast<std::uint64_t>((y >> b) & 1u) << (3 * b + 1);
    m |= static_cast<std::uint64_t>((z >> b) & 1u) << (3 * b + 2);
  }
  return m;
}

struct Leaf {
  std::uint32_t x, y, z;
  std::array<std::uint8_t, 3> rgb;
  std::uint16_t normal;
};

inline format::Tree buildTree(std::uint32_t resolution, std::vector<Leaf> leaves) {
  format::Tree t;
  t.resolution = resolution;
  t.voxel_size = 0.5f;
  t.grid_origin[0] = -1.0f;
  t.bounds_min[0] = -1.0f;
  t.bounds_max[0] = t.bounds_max[1] = t.bounds_max[2] = 0.5f * static_cast<float>(resolution) - 1.0f;
  t.metadata = "{\"test\":true}";
  std::uint32_t levels = 1;
  while ((1u << (levels - 1)) < resolution) ++levels;
  t.levels.resize(levels);
  // Current level keyed by Morton code.
  std::map<std::uint64_t, Leaf> cur;
  for (const Leaf& l : leaves) cur[morton3(l.x, l.y, l.z)] = l;
  for (std::uint32_t li = levels; li-- > 0;) {
    format::LevelData& d = t.levels[li];
    for (const auto& [code, n] : cur) {
      d.colors.insert(d.colors.end(), n.rgb.begin(), n.rgb.end());
      d.normals.push_back(n.normal);
    }
    if (li == 0) break;
    std::map<std::uint64_t, std::array<unsigned, 5>> acc;  // r,g,b,count,mask
    for (const auto& [code, n] : cur) {
      auto& a = acc[code >> 3];
      a[0] += n.rgb[0]; a[1] += n.rgb[1]; a[2] += n.rgb[2]; a[3] += 1;
      a[4] |= 1u << (code & 7u);
    }
    std::map<std::uint64_t, Leaf> up;
    format::LevelData& pd = t.levels[li - 1];
    for (const auto& [code, a] : acc) {
      Leaf p{};
      p.rgb = {static_cast<std::uint8_t>(a[0] / a[3]), static_cast<std::uint8_t>(a[1] / a[3]),
               static_cast<std::uint8_t>(a[2] / a[3])};
      p.normal = format::encodeNormalOct16(0, 0, 1);
      up[code] = p;
      pd.masks.push_back(static_cast<std::uint8_t>(a[4]));
      for (unsigned slot = 0; slot < 8; ++slot) {
        if (a[4] & (1u << slot)) continue;
        static const unsigned subsets[7] = {1, 2, 4, 3, 5, 6, 7};
        std::uint8_t f = format::kFadeInPlace;
        for (unsigned k = 0; k < 7; ++k) {
          const unsigned sib = slot ^ subsets[k];
          if (a[4] & (1u << sib)) { f = static_cast<std::uint8_t>(k); break; }
        }
        pd.fade.push_back(f);
      }
    }
    cur = std::move(up);
  }
  return t;
}

// Uses raw mt19937 output (fully specified by the standard, unlike the distributions) so the
// golden file test rebuilds the same tree on any standard library.
inline std::vector<Leaf> randomLeaves(std::uint32_t resolution, std::size_t count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  auto byte = [&] { return static_cast<std::uint8_t>(rng() & 0xFFu); };
  std::vector<Leaf> out;
  for (std::size_t i = 0; i < count; ++i) {
    Leaf l{};
    l.x = static_cast<std::uint32_t>(rng() % resolution);
    l.y = static_cast<std::uint32_t>(rng() % resolution);
    l.z = static_cast<std::uint32_t>(rng() % resolution);
    l.rgb = {byte(), byte(), byte()};
    const std::uint8_t lo = byte();
    l.normal = static_cast<std::uint16_t>(lo | (byte() << 8));
    out.push_back(l);
  }
  return out;
}

}  // namespace svo::test
