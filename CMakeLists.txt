cmake_minimum_required(VERSION 3.20)
project(svo VERSION 0.1.0 LANGUAGES C CXX)

# ---- Options (all prefixed SVO_) -------------------------------------------
option(SVO_BUILD_BAKE       "Build libsvo (the bake library: OpenVDB, OpenMesh, tinygltf)" ON)
option(SVO_BUILD_TOOLS      "Build the command-line tools (svo-bake, svo-inspect, svo-render)" ON)
option(SVO_BUILD_TESTS      "Build the GoogleTest suite and register it with CTest" ON)
option(SVO_BUILD_BENCHMARKS "Build the Google Benchmark programs" OFF)
option(SVO_BUILD_GL         "Build the OpenGL 4.5 (headless EGL) runtime backend when EGL and libepoxy are found" ON)
# Off for a user's configure (a newer compiler or another -O level may warn where GCC 12 at the
# CI's build types does not); the project's CI (scripts/test, scripts/tsan, scripts/fuzz) and the
# "dev" preset of CMakePresets.json turn it on.
option(SVO_WERROR           "Treat warnings in the project's own code as errors" OFF)
option(SVO_BUILD_FUZZERS    "Build the libFuzzer targets (needs clang)" OFF)
set(SVO_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. 'address,undefined' or 'thread' (empty: none)")

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(SvoWarnings)

if(SVO_SANITIZE)
  add_compile_options(-fsanitize=${SVO_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${SVO_SANITIZE})
endif()
if(SVO_BUILD_FUZZERS)
  # Coverage instrumentation for the project's own libraries too, so libFuzzer's feedback sees
  # the reader's, importers' and renderer's branches (the fuzz targets add -fsanitize=fuzzer).
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Threads REQUIRED)
find_package(glm REQUIRED)
find_package(TBB REQUIRED)

add_subdirectory(formats)
add_subdirectory(runtime)
if(SVO_BUILD_BAKE OR SVO_BUILD_TOOLS)
  add_subdirectory(formats/image)  # svo::image: OpenImageIO as a module loaded on first use
endif()
if(SVO_BUILD_BAKE)
  add_subdirectory(libsvo)
endif()
if(SVO_BUILD_TOOLS)
  add_subdirectory(cli)
endif()
if(SVO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SVO_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
if(SVO_BUILD_BENCHMARKS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()

# ---- Install: a CMake package exporting svo::format, svo::runtime and (when built) svo::runtime_gl
include(CMakePackageConfigHelpers)
if(TARGET svo_runtime_gl)
  set(SVO_PACKAGE_HAS_GL 1)  # svoConfig.cmake.in: find epoxy and egl for svo::runtime_gl
else()
  set(SVO_PACKAGE_HAS_GL 0)
endif()
install(EXPORT svoTargets NAMESPACE svo:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/svo)
configure_package_config_file(cmake/svoConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/svoConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/svo)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/svoConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/svoConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/svoConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/svo)
