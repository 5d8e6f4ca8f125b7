# Every <unit>_test.cc here is its own test binary socketcan_<unit>_test, labelled "unit": everything of the
# SocketCAN layer that needs no CAN socket (the host kernel has none; tests/hil runs the rest on vcan0 inside
# user-mode Linux). All link the malloc guard so the per-tick parts can prove they allocate nothing.
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(socketcan_${n} SOURCES ${t} LIBS tensorhap::socketcan tensorhap_test_malloc_guard)
endforeach()
