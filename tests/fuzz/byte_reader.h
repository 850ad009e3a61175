// Turns fuzz bytes into typed choices, front to back; past the end every read gives zero (so any
// input, even empty, describes one case). Shared by the structure-building fuzz harnesses; plain
// C++17 so that the gtest replays of committed fuzz inputs build with any compiler.
#pragma once

#include <cstdint>
#include <cstring>
#include <type_traits>

namespace svo::fuzz {

class ByteReader {
 public:
  ByteReader(const std::uint8_t* data, std::size_t size) : p_(data), n_(size) {}

  template <typename T>
  T raw() {
    static_assert(std::is_trivially_copyable_v<T>);
    unsigned char b[sizeof(T)] = {};
    const std::size_t k = n_ < sizeof(T) ? n_ : sizeof(T);
    if (k) std::memcpy(b, p_, k);
    p_ += k;
    n_ -= k;
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }
  // Uniform-ish in [lo, hi] (inclusive), from as few bytes as the span needs.
  std::uint32_t range(std::uint32_t lo, std::uint32_t hi) {
    const std::uint64_t span = std::uint64_t{hi} - lo + 1;
    std::uint64_t v = 0;
    for (std::uint64_t s = 1; s < span; s <<= 8) v = (v << 8) | raw<std::uint8_t>();
    return lo + static_cast<std::uint32_t>(v % span);
  }
  bool flag() { return raw<std::uint8_t>() & 1u; }
  double unit() { return static_cast<double>(raw<std::uint32_t>()) / 4294967295.0; }  // [0, 1]
  double between(double lo, double hi) { return lo + (hi - lo) * unit(); }
  std::size_t left() const { return n_; }

 private:
  const std::uint8_t* p_;
  std::size_t n_;
};

}  // namespace svo::fuzz
