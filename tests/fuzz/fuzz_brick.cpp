// libFuzzer target: the brick file parser of the bricked bake (svo/bake/brick.h parseBrick,
// read by `svo-bake --merge` and `--resume` from files another process or machine wrote). For
// any bytes parseBrick must return an error or a brick, never read out of bounds; a brick it
// accepts must serialize again (serializeBrick) to the same bytes and parse again to the same
// index and key, so that what --merge accepted is exactly what a brick job wrote. Build:
// -DSVO_BUILD_FUZZERS=ON with clang. docs/FUZZING.md.
#include "svo/bake/brick.h"

#include <cstdint>
#include <cstring>
#include <vector>

// After libFuzzer's byte-level mutation, rewrite the trailing FNV-1a 64 checksum (7 times in 8)
// so that mutations get past it and reach the counts and the tree checks.
extern "C" std::size_t LLVMFuzzerMutate(std::uint8_t* data, std::size_t size, std::size_t maxSize);
extern "C" std::size_t LLVMFuzzerCustomMutator(std::uint8_t* data, std::size_t size, std::size_t maxSize,
                                               unsigned int seed) {
  size = LLVMFuzzerMutate(data, size, maxSize);
  if (seed % 8 == 0 || size < 28) return size;
  const std::uint64_t h = svo::bake::fnv1a64(data, size - 8);
  for (int i = 0; i < 8; ++i) data[size - 8 + static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(h >> (8 * i));
  return size;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  svo::bake::BrickResult brick;
  std::uint64_t key = 0;
  std::uint32_t index = 0;
  if (svo::bake::parseBrick(data, size, &brick, &key, &index)) return 0;
  std::vector<std::uint8_t> again;
  if (svo::bake::serializeBrick(brick, key, index, &again)) __builtin_trap();
  if (again.size() != size || std::memcmp(again.data(), data, size) != 0) __builtin_trap();
  svo::bake::BrickResult back;
  std::uint64_t key2 = 0;
  std::uint32_t index2 = 0;
  if (svo::bake::parseBrick(again.data(), again.size(), &back, &key2, &index2)) __builtin_trap();
  if (key2 != key || index2 != index) __builtin_trap();
  return 0;
}
