# bench_scene: the scene scale curve of issue 14 (scripts/bench --only scene; docs/BENCHMARKS.md
# section 7): the CPU scene renderer with SceneLod against Embree instancing of the source meshes.
find_package(embree 3 QUIET)
if(TARGET svo_reference AND TARGET embree)
  add_executable(bench_scene bench_scene.cpp)
  target_link_libraries(bench_scene PRIVATE svo_reference svo_bake svo_runtime svo_format embree TBB::tbb)
  svo_target_warnings(bench_scene)
else()
  message(STATUS "bench/scene: svo_reference (Embree 3, meshoptimizer) missing; bench_scene not built")
endif()
