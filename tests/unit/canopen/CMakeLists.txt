# Every <unit>_test.cc here is its own test binary canopen_<unit>_test, labelled "unit". All link the malloc guard
# so each can prove its per-tick methods allocate nothing.
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(canopen_${n} SOURCES ${t} LIBS tensorhap::canopen tensorhap_test_malloc_guard)
endforeach()
