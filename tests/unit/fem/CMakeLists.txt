# Every <unit>_test.cc here is its own test binary fem_<unit>_test, labelled "unit".
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(fem_${n} SOURCES ${t} LIBS tensorhap::fem)
endforeach()
# The image test writes its own gzip/zlib fixtures. ZLIB::ZLIB from offline/ is not visible here (imported targets
# are directory-scoped), so find it again.
find_package(ZLIB REQUIRED)
target_link_libraries(fem_image_test PRIVATE ZLIB::ZLIB)
