# libsvo: the bake library (import, voxelize, levels, redundant nodes, fade directions).
# The only target that links OpenVDB, OpenMesh and tinygltf.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(OpenMesh REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)
find_package(nlohmann_json REQUIRED)

file(GLOB SVO_BAKE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(svo_bake STATIC ${SVO_BAKE_SOURCES})
add_library(svo::bake ALIAS svo_bake)
target_include_directories(svo_bake PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(svo_bake
  PUBLIC svo_format
  PRIVATE OpenVDB::openvdb OpenMeshCore PkgConfig::OIIO nlohmann_json::nlohmann_json TBB::tbb glm::glm Threads::Threads)
svo_target_warnings(svo_bake)
