# Runtime benchmark: primary-ray throughput of the CPU SVO ray tracer against Embree 3 on the
# source mesh (same camera, same thread count). Included from bench/CMakeLists.txt.
if(TARGET svo_reference)  # the Embree side is svo/reference's MeshReference
  add_executable(bench_runtime_rays bench_runtime_rays.cpp)
  target_link_libraries(bench_runtime_rays PRIVATE svo_reference svo_runtime svo_bake svo_format TBB::tbb)
  svo_target_warnings(bench_runtime_rays)
else()
  message(STATUS "bench/runtime: svo_reference (Embree 3, meshoptimizer) missing; bench_runtime_rays not built")
endif()

# LOD evaluation cost per policy next to the frame's render time (bench_lod FILE.svo).
find_package(benchmark QUIET)
if(TARGET benchmark::benchmark)
  add_executable(bench_lod bench_lod.cpp)
  target_link_libraries(bench_lod PRIVATE svo_runtime svo_format benchmark::benchmark TBB::tbb)
  svo_target_warnings(bench_lod)
endif()

# Coarse-first streaming: time to first frame and resident bytes against the whole-file open
# (bench_streaming FILE.svo; scripts/bench-streaming).
add_executable(bench_streaming bench_streaming.cpp)
target_link_libraries(bench_streaming PRIVATE svo_runtime svo_format)
svo_target_warnings(bench_streaming)
