// libFuzzer target: glTF 2.0 import (.gltf and .glb, with external buffers and images as
// companion files). The case is import_case.h; a broken contract traps with the reason on stderr.
// Build: -DSVO_BUILD_FUZZERS=ON -DSVO_BUILD_BAKE=ON with clang; docs/FUZZING.md.
#include "import_case.h"

#include <cstdio>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const svo::fuzz::Outcome o = svo::fuzz::importGltfCase(data, size);
  if (!o.failure.empty()) {
    std::fprintf(stderr, "fuzz_import_gltf: %s\n", o.failure.c_str());
    __builtin_trap();
  }
  return o.imported ? 0 : -1;  // -1: not imported (could reach host files), not kept in the corpus
}
