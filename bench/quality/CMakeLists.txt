# bench_quality: error against cost / memory and voxelization fidelity CSVs (docs/REFERENCE.md).
if(TARGET svo_reference)
  add_executable(bench_quality bench_quality.cpp)
  target_link_libraries(bench_quality PRIVATE svo_reference svo_bake svo_runtime svo_format TBB::tbb)
  svo_target_warnings(bench_quality)
endif()
