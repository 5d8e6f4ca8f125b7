# rt/: everything the real-time process runs. Each part is its own target and links only the ones listed before it
# (a dependency in the wrong direction fails to build):
#   bank (std + POSIX)  ->  device, safety, loop (Eigen)  ->  contact (bank, Eigen, libccd)  ->  controller
# Nothing here may depend on offline/, drivers/, CHOLMOD, LCM, glib or a config parser.
find_package(ccd REQUIRED)

# The bank format: the one library both offline/ (writer) and rt/ (reader) use.
add_library(tensorhap_bank
  bank/src/bank.cc
  bank/src/writer.cc
  bank/src/bvh.cc
  bank/src/crc32c.cc)
add_library(tensorhap::bank ALIAS tensorhap_bank)
set_target_properties(tensorhap_bank PROPERTIES EXPORT_NAME bank OUTPUT_NAME tensorhap_bank)
target_include_directories(tensorhap_bank PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/bank/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tensorhap_bank PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
install(TARGETS tensorhap_bank EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY bank/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})

# th_rt_lib(<part> DEPS <public deps>): headers in <part>/include, sources <part>/src/*.cc (none: header-only).
function(th_rt_lib part)
  cmake_parse_arguments(L "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/src/*.cc)
  if(srcs)
    add_library(tensorhap_rt_${part} ${srcs})
    target_include_directories(tensorhap_rt_${part} PUBLIC
      $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/${part}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(tensorhap_rt_${part} PUBLIC ${L_DEPS} PRIVATE ${L_PRIVATE_DEPS}
                          $<BUILD_INTERFACE:tensorhap_warnings>)
  else()
    add_library(tensorhap_rt_${part} INTERFACE)
    target_include_directories(tensorhap_rt_${part} INTERFACE
      $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/${part}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
    target_link_libraries(tensorhap_rt_${part} INTERFACE ${L_DEPS})
  endif()
  add_library(tensorhap::rt_${part} ALIAS tensorhap_rt_${part})
  set_target_properties(tensorhap_rt_${part} PROPERTIES EXPORT_NAME rt_${part})
  install(TARGETS tensorhap_rt_${part} EXPORT tensorhapTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY ${part}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
endfunction()

th_rt_lib(device     DEPS Eigen3::Eigen)
th_rt_lib(safety     DEPS tensorhap::rt_device Eigen3::Eigen)
th_rt_lib(loop       DEPS Threads::Threads PRIVATE_DEPS rt)
th_rt_lib(contact    DEPS tensorhap::bank Eigen3::Eigen PRIVATE_DEPS ccd)
# The dense kernels (rt/contact/src/kernels.cc) mark their reductions `omp simd`: vectorized, without OpenMP's
# run-time library (no threads, nothing that allocates or blocks).
set(TENSORHAP_SIMD_FLAGS -fopenmp-simd CACHE INTERNAL "")
target_compile_options(tensorhap_rt_contact PRIVATE ${TENSORHAP_SIMD_FLAGS})
th_rt_lib(controller DEPS tensorhap::rt_contact tensorhap::rt_safety tensorhap::rt_device tensorhap::rt_loop)
