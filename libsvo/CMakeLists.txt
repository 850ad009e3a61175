# libsvo: the bake library (import, voxelize, levels, redundant nodes, fade directions).
# The only target that links OpenVDB, OpenMesh and tinygltf.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(OpenMesh REQUIRED)
find_package(nlohmann_json REQUIRED)

file(GLOB SVO_BAKE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(svo_bake STATIC ${SVO_BAKE_SOURCES})
add_library(svo::bake ALIAS svo_bake)
target_include_directories(svo_bake PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(svo_bake
  PUBLIC svo_format
  PRIVATE OpenVDB::openvdb OpenMeshCore svo_image nlohmann_json::nlohmann_json TBB::tbb glm::glm Threads::Threads)
svo_target_warnings(svo_bake)

# svo_reference: the mesh references of docs/REFERENCE.md (Embree ray tracer of the source mesh
# with the runtime's image model, meshoptimizer LOD chain, voxelization fidelity). Links the bake
# library and the runtime; the runtime never depends on it.
find_package(embree 3 QUIET)
find_package(meshoptimizer QUIET)
if(TARGET embree AND TARGET meshoptimizer::meshoptimizer AND TARGET svo_runtime)
  file(GLOB SVO_REFERENCE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/reference/*.cpp)
  add_library(svo_reference STATIC ${SVO_REFERENCE_SOURCES})
  add_library(svo::reference ALIAS svo_reference)
  target_link_libraries(svo_reference
    PUBLIC svo_bake svo_runtime svo_format glm::glm
    PRIVATE embree meshoptimizer::meshoptimizer TBB::tbb Threads::Threads)
  svo_target_warnings(svo_reference)
else()
  message(STATUS "libsvo: Embree 3 or meshoptimizer missing; svo_reference (mesh references) not built")
endif()
