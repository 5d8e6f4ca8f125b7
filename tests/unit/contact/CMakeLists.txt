# Every <unit>_test.cc here is its own test binary contact_<unit>_test, labelled "unit".
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(contact_${n} SOURCES ${t} LIBS tensorhap::rt_contact tensorhap::builder)
endforeach()
# The units of rt/contact/src (kernels, inverse, blocks, broad phase, tip) are tested directly through its private
# headers, each in its own binary.
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  target_include_directories(contact_${n} PRIVATE ${PROJECT_SOURCE_DIR}/rt/contact/src)
endforeach()
