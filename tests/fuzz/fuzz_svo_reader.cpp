// libFuzzer target: the .svo reader's quick and full validation, then a traversal of every
// level through childIndex/fadeIndex and the direction table, which must stay in bounds for any
// file that passes full validation. Build: -DSVO_BUILD_FUZZERS=ON with clang.
#include "svo/format/format.h"

#include <cstdint>
#include <cstring>
#include <vector>

namespace {
std::uint64_t get64(const std::uint8_t* p) {
  std::uint64_t v;
  std::memcpy(&v, p, 8);
  return v;
}
void put64(std::uint8_t* p, std::uint64_t v) { std::memcpy(p, &v, 8); }
}  // namespace

// Structure-aware mutation: after libFuzzer's byte-level mutation, recompute every section
// checksum whose section lies inside the buffer, the file size field and the header checksum,
// so that mutated files get past the checksums and exercise the level-data checks and the
// traversal. (Little-endian host assumed, as everywhere in the project.)
extern "C" std::size_t LLVMFuzzerMutate(std::uint8_t* data, std::size_t size, std::size_t maxSize);
extern "C" std::size_t LLVMFuzzerCustomMutator(std::uint8_t* data, std::size_t size, std::size_t maxSize,
                                               unsigned int seed) {
  size = LLVMFuzzerMutate(data, size, maxSize);
  if (seed % 8 == 0 || size < 128) return size;  // sometimes keep the raw mutation
  put64(data + 16, size);
  std::uint32_t count;
  std::memcpy(&count, data + 36, 4);
  const std::uint64_t tableEnd = 128 + 32ull * count;
  if (count > 4096 || tableEnd > size) return size;
  for (std::uint32_t s = 0; s < count; ++s) {
    std::uint8_t* e = data + 128 + 32 * s;
    const std::uint64_t off = get64(e + 8), len = get64(e + 16);
    if (off <= size && len <= size - off) put64(e + 24, svo::format::svo64(data + off, len));
  }
  put64(data + 104, 0);
  put64(data + 104, svo::format::svo64(data, tableEnd));
  return size;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // Copy into an aligned buffer, as mmap would give.
  std::vector<std::uint64_t> aligned((size + 7) / 8 + 1);
  std::memcpy(aligned.data(), data, size);
  const auto* bytes = reinterpret_cast<const std::uint8_t*>(aligned.data());
  svo::format::View v;
  if (svo::format::View::parse(bytes, size, &v)) return 0;
  if (v.validateFull()) return 0;
  volatile std::uint64_t sink = 0;
  for (std::uint32_t l = 0; l + 1 < v.levelCount(); ++l) {
    const svo::format::LevelView& lv = v.level(l);
    for (std::uint64_t i = 0; i < lv.node_count; ++i)
      for (unsigned s = 0; s < 8; ++s) {
        if (lv.mask(i) & (1u << s)) {
          const std::uint64_t c = lv.childIndex(i, s);
          if (c >= v.level(l + 1).node_count) __builtin_trap();
          sink = sink + v.level(l + 1).colors[3 * c];
        } else {
          const unsigned f = lv.fadeIndex(i, s);
          if (f >= v.directionsPerSlot()) __builtin_trap();
          sink = sink + static_cast<std::uint64_t>(v.direction(s, f)[0] + 1.0f);
        }
      }
  }
  // Determinism of the writer is checked by the unit tests; here: re-serializing is not
  // possible without the Tree, so only the reader is fuzzed.
  return 0;
}
