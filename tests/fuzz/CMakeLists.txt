# libFuzzer targets (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DSVO_BUILD_FUZZERS=ON
add_executable(fuzz_svo_reader fuzz_svo_reader.cpp)
target_link_libraries(fuzz_svo_reader PRIVATE svo_format)
target_compile_options(fuzz_svo_reader PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_options(fuzz_svo_reader PRIVATE -fsanitize=fuzzer,address,undefined)
