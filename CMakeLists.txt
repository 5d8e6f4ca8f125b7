cmake_minimum_required(VERSION 3.25)
project(tensorhap VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Hard-real-time haptic rendering of linear-elastic organs from precomputed tensor banks")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(TENSORHAP_WERROR "Treat warnings as errors (CI turns this on)" OFF)
option(TENSORHAP_BUILD_TESTS "Build the tests" ON)
option(TENSORHAP_BUILD_BENCH "Build the benchmarks" ON)
option(TENSORHAP_FUZZ "Build libFuzzer targets (needs clang)" OFF)
set(TENSORHAP_SANITIZE "" CACHE STRING "Sanitizer build: '', 'address;undefined' or 'thread'")

add_library(tensorhap_warnings INTERFACE)
target_compile_options(tensorhap_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                       $<$<BOOL:${TENSORHAP_WERROR}>:-Werror>)
if(TENSORHAP_SANITIZE)
  string(REPLACE ";" "," _san "${TENSORHAP_SANITIZE}")
  add_compile_options(-fsanitize=${_san} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${_san})
endif()

include(GNUInstallDirs)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)

# rt/ first: it owns the bank format and links nothing but the C++ library and Eigen.
add_subdirectory(rt)
add_subdirectory(offline)
add_subdirectory(drivers)
# The LCM types (non-real-time consumers only: the bridge and the visualizer).
add_subdirectory(msg)
add_subdirectory(bridge)
add_subdirectory(apps)
add_subdirectory(viz)

if(TENSORHAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# Exported CMake package: find_package(tensorhap) gives tensorhap::bank and tensorhap::offline.
include(CMakePackageConfigHelpers)
install(EXPORT tensorhapTargets NAMESPACE tensorhap:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tensorhap)
configure_package_config_file(cmake/tensorhapConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/tensorhapConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tensorhap)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/tensorhapConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/tensorhapConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/tensorhapConfigVersion.cmake
              cmake/FindCHOLMOD.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tensorhap)
install(DIRECTORY config/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tensorhap/config)

# Deployment: systemd units, default configuration, tmpfiles/sysusers (cmake/Deploy.cmake), and the .deb
# (cmake/Packaging.cmake, `cpack -G DEB`). docs/operations.md.
include(cmake/Deploy.cmake)
include(cmake/Packaging.cmake)
