// Internal helpers of the format library: little-endian loads/stores and layout arithmetic.
#pragma once

#include "svo/format/layout.h"

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace svo::format::detail {

inline std::uint16_t load16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
inline std::uint32_t load32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
inline std::uint64_t load64(const std::uint8_t* p) {
  return static_cast<std::uint64_t>(load32(p)) | (static_cast<std::uint64_t>(load32(p + 4)) << 32);
}
inline void store16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline void store32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
inline void store64(std::uint8_t* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
inline void storeF32(std::uint8_t* p, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  store32(p, u);
}
inline float loadF32(const std::uint8_t* p) {
  const std::uint32_t u = load32(p);
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
inline int popcount8(std::uint8_t v) { return __builtin_popcount(v); }
inline int popcount64(std::uint64_t v) { return __builtin_popcountll(v); }
inline std::uint32_t log2u(std::uint32_t v) { return static_cast<std::uint32_t>(31 - __builtin_clz(v)); }
inline std::uint64_t pad32(std::uint64_t v) { return (v + 31u) & ~std::uint64_t{31}; }

// Content sizes of the per-level sections, for node count n and redundant count r.
inline std::uint64_t masksBytes(std::uint64_t n) { return n; }
inline std::uint64_t ranksBytes(std::uint64_t n) { return 4 * ((n + kRankBlock - 1) / kRankBlock); }
inline std::uint64_t colorsBytes(std::uint64_t n) { return 3 * n; }
inline std::uint64_t normalsBytes(std::uint64_t n) { return 2 * n; }
inline std::uint64_t shapeBytes(std::uint64_t n) { return n; }
inline std::uint64_t fadeBytes(std::uint64_t r) { return (r + 1) / 2; }
inline std::uint64_t directionsBytes() {
  return sizeof(DirectionTableHeader) + 16ull * kDirectionSlots * kDirectionsPerSlot;
}

// svo64 of `size` bytes given in pieces (the streaming writer): update() with consecutive
// pieces totalling `size` bytes, then value() equals svo64 of their concatenation.
class Svo64Stream {
 public:
  explicit Svo64Stream(std::uint64_t size);
  void update(const std::uint8_t* p, std::size_t n);
  std::uint64_t value() const;

 private:
  std::uint64_t h_;
  std::uint8_t tail_[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  unsigned tailBytes_ = 0;
};

// Header field decoding from raw bytes (layout.h offsets).
void decodeHeader(const std::uint8_t* p, FileHeader* h);
void encodeHeader(const FileHeader& h, std::uint8_t* p);
void decodeSection(const std::uint8_t* p, SectionEntry* e);
void encodeSection(const SectionEntry& e, std::uint8_t* p);

}  // namespace svo::format::detail
