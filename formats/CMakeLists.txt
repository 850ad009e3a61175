# svo::format: the .svo layout, writer and validating reader. Standard library only.
add_library(svo_format STATIC src/format.cpp src/reader.cpp src/up_axis.cpp src/writer.cpp)
add_library(svo::format ALIAS svo_format)
set_target_properties(svo_format PROPERTIES EXPORT_NAME format)
target_include_directories(svo_format PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
svo_target_warnings(svo_format)
install(TARGETS svo_format EXPORT svoTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/svo DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
