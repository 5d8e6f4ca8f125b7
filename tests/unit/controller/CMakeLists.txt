# Every <unit>_test.cc here is its own test binary controller_<unit>_test, labelled "unit".
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(controller_${n} SOURCES ${t} LIBS tensorhap::rt_controller tensorhap::rig_sim tensorhap::builder)
endforeach()

# controller_no_alloc_test compiles the rt/ and drivers/sim sources itself, with EIGEN_RUNTIME_NO_MALLOC and
# assertions on, so that Eigen's run-time no-malloc flag is really checked (it is an assertion, off under NDEBUG) and
# no library in the binary was compiled without it. The bank comes from the tensorhap-build tool.
file(GLOB no_alloc_srcs CONFIGURE_DEPENDS
  ${PROJECT_SOURCE_DIR}/rt/bank/src/*.cc ${PROJECT_SOURCE_DIR}/rt/device/src/*.cc
  ${PROJECT_SOURCE_DIR}/rt/safety/src/*.cc ${PROJECT_SOURCE_DIR}/rt/contact/src/*.cc
  ${PROJECT_SOURCE_DIR}/rt/controller/src/*.cc ${PROJECT_SOURCE_DIR}/rt/loop/src/*.cc
  ${PROJECT_SOURCE_DIR}/drivers/sim/src/*.cc)
th_test(controller_no_alloc_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/no_alloc.cc ${no_alloc_srcs}
        LIBS tensorhap_test_malloc_guard Eigen3::Eigen ccd Threads::Threads rt)
target_include_directories(controller_no_alloc_test PRIVATE
  ${PROJECT_SOURCE_DIR}/rt/bank/include ${PROJECT_SOURCE_DIR}/rt/device/include ${PROJECT_SOURCE_DIR}/rt/safety/include
  ${PROJECT_SOURCE_DIR}/rt/contact/include ${PROJECT_SOURCE_DIR}/rt/controller/include
  ${PROJECT_SOURCE_DIR}/rt/loop/include ${PROJECT_SOURCE_DIR}/drivers/sim/include)
target_compile_definitions(controller_no_alloc_test PRIVATE EIGEN_RUNTIME_NO_MALLOC)
target_compile_options(controller_no_alloc_test PRIVATE -UNDEBUG ${TENSORHAP_SIMD_FLAGS})
add_dependencies(controller_no_alloc_test tensorhap-build)
