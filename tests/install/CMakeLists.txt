# Installs the project into a scratch prefix and builds a tiny consumer against the installed
# CMake package (find_package(svo) + svo::runtime, and svo::runtime_gl when the OpenGL backend
# is built), then runs it on the golden file.
add_test(NAME install.consumer COMMAND ${CMAKE_COMMAND}
  -DBUILD_DIR=${CMAKE_BINARY_DIR}
  -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
  -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work
  -DGOLDEN=${CMAKE_CURRENT_SOURCE_DIR}/../data/golden_v1_0.svo
  -DEXAMPLES_DIR=${PROJECT_SOURCE_DIR}/examples
  -DGENERATOR=${CMAKE_GENERATOR}
  "-DSANITIZE=${SVO_SANITIZE}"
  "-DWITH_GL=$<TARGET_EXISTS:svo_runtime_gl>"
  -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
set_tests_properties(install.consumer PROPERTIES LABELS install TIMEOUT 600 RUN_SERIAL TRUE)

# The runtime-only build an application needs (README, "Runtime only"): a plain Release configure
# of this source tree with -DSVO_BUILD_BAKE=OFF -DSVO_BUILD_TOOLS=OFF -DSVO_BUILD_TESTS=OFF, built
# and installed into a scratch prefix, then the same consumer against it.
add_test(NAME install.runtime_only COMMAND ${CMAKE_COMMAND}
  -DRUNTIME_ONLY=ON
  -DPROJECT_DIR=${PROJECT_SOURCE_DIR}
  -DLAUNCHER=${CMAKE_CXX_COMPILER_LAUNCHER}
  -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
  -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work-runtime
  -DGOLDEN=${CMAKE_CURRENT_SOURCE_DIR}/../data/golden_v1_0.svo
  -DEXAMPLES_DIR=${PROJECT_SOURCE_DIR}/examples
  -DGENERATOR=${CMAKE_GENERATOR}
  "-DWITH_GL=$<TARGET_EXISTS:svo_runtime_gl>"
  -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
set_tests_properties(install.runtime_only PROPERTIES LABELS install TIMEOUT 900 RUN_SERIAL TRUE)
