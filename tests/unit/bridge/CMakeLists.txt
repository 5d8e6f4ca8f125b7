# Every <unit>_test.cc here is its own test binary bridge_<unit>_test, labelled "unit". The fixtures build their
# banks with the real builder (tests may link offline/; the bridge itself does not).
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(bridge_${n} SOURCES ${t} LIBS tensorhap::bridge tensorhap::rt_contact tensorhap::builder)
endforeach()

# Decodes an lcm-logger file of a bridge session and checks it (tests/integration/bridge_lcm.sh).
add_executable(bridge_log_check log_check.cc)
target_link_libraries(bridge_log_check PRIVATE tensorhap::lcm_types $<BUILD_INTERFACE:tensorhap_warnings>)

# The program's one-line failures before it starts (label integration, like rigsim_cli_errors).
add_test(NAME bridge_cli_errors COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_errors.sh $<TARGET_FILE:tensorhap-bridge>
                                        ${PROJECT_SOURCE_DIR})
set_tests_properties(bridge_cli_errors PROPERTIES LABELS "integration" TIMEOUT 60)
