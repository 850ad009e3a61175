# svo::runtime: what applications link. Format reader + GLM + TBB only (no OpenVDB, OpenMesh,
# tinygltf; the header-only nlohmann_json privately, for scene files). Image output (PNG/EXR) lives in the CLI, not here.
file(GLOB SVO_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(NOT SVO_RUNTIME_SOURCES)
  return()
endif()
# The version macros of the headers must be the project's version.
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/include/svo/runtime/version.h svo_version_line REGEX "define SVO_VERSION_STRING")
if(NOT svo_version_line MATCHES "\"${PROJECT_VERSION}\"")
  message(FATAL_ERROR "runtime/include/svo/runtime/version.h says ${svo_version_line}, the project is ${PROJECT_VERSION}")
endif()
add_library(svo_runtime STATIC ${SVO_RUNTIME_SOURCES})
add_library(svo::runtime ALIAS svo_runtime)
set_target_properties(svo_runtime PROPERTIES EXPORT_NAME runtime)
target_include_directories(svo_runtime PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# nlohmann_json (header only) reads the scene files (src/scene_file.cpp); BUILD_INTERFACE keeps it
# out of the exported target, so an application's find_package(svo) does not need it.
find_package(nlohmann_json REQUIRED)
target_link_libraries(svo_runtime PUBLIC svo_format glm::glm PRIVATE TBB::tbb Threads::Threads
  $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
svo_target_warnings(svo_runtime)
install(TARGETS svo_runtime EXPORT svoTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/svo DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
if(SVO_BUILD_GL AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/gl/CMakeLists.txt)
  add_subdirectory(gl)
endif()
