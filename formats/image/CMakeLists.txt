# svo::image (static, no OpenImageIO link): image reading and writing for libsvo's importers and
# the CLIs, through libsvo_image_oiio.so (a module, the only target linking OpenImageIO), loaded
# on first use so that programs that never touch an image do not pay for loading OpenImageIO's
# ~250 libraries at every start (svo/image/image_io.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(OIIO REQUIRED IMPORTED_TARGET OpenImageIO)

add_library(svo_image_oiio MODULE src/image_oiio_module.cpp)
target_link_libraries(svo_image_oiio PRIVATE PkgConfig::OIIO)
# Only the C entry points are exported; the build tree keeps it where an installed program
# would look (bin/../LIBDIR/svo), so programs in build/*/ find it the same way.
set_target_properties(svo_image_oiio PROPERTIES
  PREFIX "lib" OUTPUT_NAME svo_image_oiio
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/${CMAKE_INSTALL_LIBDIR}/svo)
svo_target_warnings(svo_image_oiio)
install(TARGETS svo_image_oiio LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/svo)

file(RELATIVE_PATH SVO_IMAGE_FROM_BINDIR ${CMAKE_INSTALL_FULL_BINDIR}
  ${CMAKE_INSTALL_FULL_LIBDIR}/svo/libsvo_image_oiio.so)
add_library(svo_image STATIC src/image_io.cpp)
target_include_directories(svo_image PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_definitions(svo_image PRIVATE
  "SVO_IMAGE_MODULE_FROM_BINDIR=\"${SVO_IMAGE_FROM_BINDIR}\""
  "SVO_IMAGE_MODULE_BUILD=\"$<TARGET_FILE:svo_image_oiio>\""
  "SVO_IMAGE_BUILD_DIR=\"${CMAKE_BINARY_DIR}\""
  "SVO_IMAGE_MODULE_INSTALLED=\"${CMAKE_INSTALL_FULL_LIBDIR}/svo/libsvo_image_oiio.so\"")
target_link_libraries(svo_image PRIVATE ${CMAKE_DL_LIBS})
add_dependencies(svo_image svo_image_oiio)  # whatever links svo_image gets the module built
svo_target_warnings(svo_image)
