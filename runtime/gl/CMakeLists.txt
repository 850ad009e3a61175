# svo::runtime_gl: the OpenGL 4.5 backend (headless EGL, libepoxy). Built when SVO_BUILD_GL is
# ON and pkg-config finds `epoxy` and `egl`; otherwise skipped with a status message and the
# CPU backend stays the only one. docs/GL.md describes the design.
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  # GLOBAL: the GL tests call epoxy directly (raising GL errors on purpose).
  pkg_check_modules(SVO_EPOXY QUIET IMPORTED_TARGET GLOBAL epoxy)
  pkg_check_modules(SVO_EGL QUIET IMPORTED_TARGET GLOBAL egl)
endif()
if(NOT PkgConfig_FOUND OR NOT SVO_EPOXY_FOUND OR NOT SVO_EGL_FOUND)
  message(STATUS "svo: OpenGL backend not built (pkg-config modules epoxy and egl not both found)")
  return()
endif()
file(GLOB SVO_RUNTIME_GL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(svo_runtime_gl STATIC ${SVO_RUNTIME_GL_SOURCES})
add_library(svo::runtime_gl ALIAS svo_runtime_gl)
set_target_properties(svo_runtime_gl PROPERTIES EXPORT_NAME runtime_gl)
target_include_directories(svo_runtime_gl PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# The runtime's private headers (runtime/src): the node-granular LOD setup the CPU tracers use
# (cpu_trace.h initNodeLod), so both backends draw from the same thresholds.
target_include_directories(svo_runtime_gl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../src)
target_link_libraries(svo_runtime_gl PUBLIC svo_runtime PRIVATE PkgConfig::SVO_EPOXY PkgConfig::SVO_EGL)
svo_target_warnings(svo_runtime_gl)
# Installed as svo::runtime_gl; svoConfig.cmake finds epoxy and egl again through pkg-config
# (the imported PkgConfig:: targets the static library's link interface names).
install(TARGETS svo_runtime_gl EXPORT svoTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/svo DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
message(STATUS "svo: OpenGL backend enabled (epoxy ${SVO_EPOXY_VERSION}, egl ${SVO_EGL_VERSION})")
