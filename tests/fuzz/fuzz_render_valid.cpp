// libFuzzer target: the CPU renderer on trees that pass full validation but are odd (single
// voxel, full grid, parents missing seven children, any fade index, extreme bounds), at any
// camera, lambda and transition. The case is render_case.h; a broken promise traps with the
// reason on stderr. Build: -DSVO_BUILD_FUZZERS=ON with clang; docs/FUZZING.md.
#include "render_case.h"

#include <cstdio>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string failure = svo::fuzz::renderFuzzCase(data, size);
  if (!failure.empty()) {
    std::fprintf(stderr, "fuzz_render_valid: %s\n", failure.c_str());
    __builtin_trap();
  }
  return 0;
}
