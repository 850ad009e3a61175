# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DSVO_BUILD_FUZZERS=ON.
# docs/FUZZING.md lists them; scripts/fuzz builds and runs them.
function(svo_add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  svo_target_warnings(${name})
endfunction()

svo_add_fuzzer(fuzz_svo_reader svo_format)
svo_add_fuzzer(fuzz_render_valid svo_runtime svo_format)
if(SVO_BUILD_BAKE)
  find_package(nlohmann_json REQUIRED)
  svo_add_fuzzer(fuzz_import_gltf svo_bake nlohmann_json::nlohmann_json)
  svo_add_fuzzer(fuzz_import_mesh svo_bake)
  svo_add_fuzzer(fuzz_brick svo_bake)
endif()
