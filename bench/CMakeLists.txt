# Benchmark programs (SVO_BUILD_BENCHMARKS=ON). Never part of the test suite.
if(SVO_BUILD_BAKE)
  # OpenVDB's meshToVolume alone, with the voxelizer's exact call (scripts/bench-bake).
  list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
  find_package(OpenVDB REQUIRED)
  add_executable(bench-meshtovolume bake/bench_meshtovolume.cpp)
  target_link_libraries(bench-meshtovolume PRIVATE svo_bake OpenVDB::openvdb TBB::tbb)
  svo_target_warnings(bench-meshtovolume)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/runtime/CMakeLists.txt)
  add_subdirectory(runtime)
endif()
if(TARGET svo_runtime_gl)
  # The OpenGL backend's frame, evaluation and memory figures (scripts/bench-gl).
  add_executable(bench-gl gl/bench_gl.cpp)
  target_link_libraries(bench-gl PRIVATE svo_runtime_gl svo_runtime svo_format)
  svo_target_warnings(bench-gl)
endif()
