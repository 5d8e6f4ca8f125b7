find_package(GTest REQUIRED)

set(TENSORHAP_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)

# th_test(<name> SOURCES ... [LIBS ...] [LABELS ...]): one small binary per unit, labelled for ctest -L.
function(th_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main $<BUILD_INTERFACE:tensorhap_warnings>)
  target_compile_definitions(${name} PRIVATE
    TENSORHAP_TEST_DATA="${TENSORHAP_TEST_DATA}"
    TENSORHAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    TENSORHAP_BINARY_DIR="${PROJECT_BINARY_DIR}")
  if(NOT T_LABELS)
    set(T_LABELS unit)
  endif()
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}")
  if("unit" IN_LIST T_LABELS)
    set_property(GLOBAL APPEND PROPERTY TENSORHAP_UNIT_TEST_TARGETS ${name})
  endif()
endfunction()

add_subdirectory(unit)
add_subdirectory(fuzz)
add_subdirectory(extremes)
add_subdirectory(fidelity)
if(TENSORHAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# Formatting is part of the suite: clang-format must agree with every C++ file in the tree.
find_program(CLANG_FORMAT clang-format)
if(CLANG_FORMAT)
  add_test(NAME format_check COMMAND ${CMAKE_COMMAND} -DCLANG_FORMAT=${CLANG_FORMAT} -DSRC=${PROJECT_SOURCE_DIR}
                                     -P ${PROJECT_SOURCE_DIR}/cmake/FormatCheck.cmake)
  set_tests_properties(format_check PROPERTIES LABELS "unit;format")
endif()

# tensorhapd as a process on the simulated rig (not in the sanitizer pass: the daemon locks its memory).
add_test(NAME tensorhapd_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/tensorhapd_smoke.sh
                                       ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(tensorhapd_smoke PROPERTIES LABELS "integration" TIMEOUT 120)
add_subdirectory(hil)
# systemd units, the notify/watchdog supervisor, install layout and the .deb (docs/operations.md).
add_subdirectory(deploy)
# tensorhap-viz against a replayed log: its CLI, and the page in headless Chromium (docs/viz.md).
add_subdirectory(integration/viz)
# tensorhap-bridge + tensorhapd + lcm-logger over udpm:// in a private network namespace (docs/bridge.md).
add_test(NAME bridge_lcm COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/integration/bridge_lcm.sh
                                 ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(bridge_lcm PROPERTIES LABELS "integration" TIMEOUT 120 SKIP_RETURN_CODE 77)
# The Java types jar for lcm-spy (msg/CMakeLists.txt, not built by default): built here, then bridge_lcm decodes its
# recorded session with it (tests/integration/LogDecode.java).
if(TARGET lcm_java_types)
  add_test(NAME lcm_java_types_build COMMAND ${CMAKE_COMMAND} --build ${PROJECT_BINARY_DIR} --target lcm_java_types)
  set_tests_properties(lcm_java_types_build PROPERTIES LABELS "integration" FIXTURES_SETUP lcm_java_types)
  set_tests_properties(bridge_lcm PROPERTIES FIXTURES_REQUIRED lcm_java_types)
endif()

# Every unit-labelled test binary (and, through its own dependencies, what it runs, such as tensorhap-build): the
# sanitizer pass (scripts/fuzz --unit-tests) builds this target instead of the daemons, the viewer and the HIL tools.
get_property(_unit_targets GLOBAL PROPERTY TENSORHAP_UNIT_TEST_TARGETS)
add_custom_target(tensorhap_unit_tests)
add_dependencies(tensorhap_unit_tests ${_unit_targets})
