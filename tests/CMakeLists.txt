find_package(GTest REQUIRED)
include(GoogleTest)

# svo_add_test_dir(<dir> <libs...>): one test executable per folder, every test_*.cpp in it.
function(svo_add_test_dir dir)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.cpp)
  if(NOT srcs)
    return()
  endif()
  set(target svo_tests_${dir})
  add_executable(${target} ${srcs})
  target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main Threads::Threads)
  target_compile_definitions(${target} PRIVATE
    SVO_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
    SVO_ASSIMP_MODELS_DIR="/usr/share/assimp/models"
    SVO_BINARY_DIR="${CMAKE_BINARY_DIR}")
  svo_target_warnings(${target})
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS ${dir})
endfunction()

svo_add_test_dir(format svo_format)
svo_add_test_dir(runtime svo_runtime svo_format)
# test_camera_path.cpp reads formats/svo-camera-path.schema.json to hold it to the reader's rules.
find_package(nlohmann_json REQUIRED)
target_link_libraries(svo_tests_runtime PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(svo_tests_runtime PRIVATE SVO_FORMATS_DIR="${PROJECT_SOURCE_DIR}/formats")
if(TARGET svo_image_oiio)  # SvoRender.ImageModuleIsFoundOrNamed
  target_compile_definitions(svo_tests_runtime PRIVATE "SVO_IMAGE_MODULE_PATH=\"$<TARGET_FILE:svo_image_oiio>\"")
endif()
if(TARGET svo_runtime_gl)  # the OpenGL backend's cross-checks reuse the runtime tests' shapes
  svo_add_test_dir(gl svo_runtime_gl svo_runtime svo_format)
  target_sources(svo_tests_gl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/runtime/shapes.cpp)
  target_include_directories(svo_tests_gl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/runtime)
  target_link_libraries(svo_tests_gl PRIVATE PkgConfig::SVO_EPOXY)  # GL calls of the error tests
endif()
# Concurrency tests (label "concurrency"; scripts/tsan runs them under ThreadSanitizer).
svo_add_test_dir(concurrency svo_runtime svo_format)
target_sources(svo_tests_concurrency PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/runtime/shapes.cpp)
target_include_directories(svo_tests_concurrency PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/runtime)
if(SVO_BUILD_BAKE)
  target_link_libraries(svo_tests_concurrency PRIVATE svo_bake)
  target_compile_definitions(svo_tests_concurrency PRIVATE SVO_HAVE_BAKE=1)
endif()
if(SVO_BUILD_BAKE)
  svo_add_test_dir(bake svo_bake svo_runtime svo_format)  # svo_runtime: test_bake_scene.cpp loads the scene files
  foreach(tool svo-bake svo-subdivide)  # test_bake_cli.cpp, test_subdivide.cpp run them
    if(TARGET ${tool})
      add_dependencies(svo_tests_bake ${tool})
    endif()
  endforeach()
endif()
if(TARGET svo_reference)  # the Embree mesh reference, mesh LOD chain and fidelity metrics
  svo_add_test_dir(reference svo_reference svo_bake svo_runtime svo_format)
  target_link_libraries(svo_tests_reference PRIVATE svo_image)  # reads the CLI's PNGs
  foreach(tool svo-reference svo-bake svo-render)  # test_reference_cli.cpp runs them
    if(TARGET ${tool})
      add_dependencies(svo_tests_reference ${tool})
    endif()
  endforeach()
endif()
if(SVO_BUILD_TOOLS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/cli/CMakeLists.txt)
  add_subdirectory(cli)
endif()
if(SVO_BUILD_TOOLS AND TARGET svo_cli_common)
  svo_add_test_dir(cli_common svo_cli_common)  # the exit-code mapping the CLIs share
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/install/CMakeLists.txt)
  add_subdirectory(install)
endif()
