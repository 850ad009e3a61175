# Installs the project into a scratch prefix and builds a tiny consumer against the installed
# CMake package (find_package(svo) + svo::runtime, and svo::runtime_gl when the OpenGL backend
# is built), then runs it on the golden file.
add_test(NAME install.consumer COMMAND ${CMAKE_COMMAND}
  -DBUILD_DIR=${CMAKE_BINARY_DIR}
  -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/consumer
  -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/work
  -DGOLDEN=${CMAKE_CURRENT_SOURCE_DIR}/../data/golden_v1_0.svo
  -DGENERATOR=${CMAKE_GENERATOR}
  "-DSANITIZE=${SVO_SANITIZE}"
  "-DWITH_GL=$<TARGET_EXISTS:svo_runtime_gl>"
  -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
set_tests_properties(install.consumer PROPERTIES LABELS install TIMEOUT 600 RUN_SERIAL TRUE)
