# Every <unit>_test.cc here is its own test binary can_<unit>_test, labelled "unit": the CANopen master and the can
# rig, against drivers/rigsim's simulated drives on an in-memory bus (SocketCAN itself is tested on vcan, tests/hil).
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(can_${n} SOURCES ${t} LIBS tensorhap::rig_can tensorhap::rigsim tensorhap_test_malloc_guard)
endforeach()
