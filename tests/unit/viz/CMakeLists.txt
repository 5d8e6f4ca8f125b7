# Every <unit>_test.cc here is its own test binary viz_<unit>_test, labelled "unit": the gateway's non-network parts.
if(NOT TARGET tensorhap::viz_core)
  return()
endif()
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(viz_${n} SOURCES ${t} LIBS tensorhap::viz_core)
endforeach()
