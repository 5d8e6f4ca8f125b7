# Hardware-in-the-loop tests, label "hil": they need SocketCAN, which the host kernel lacks, so each runs inside a
# user-mode Linux guest with vcan0 (uml_run.sh; Debian's user-mode-linux, installed by scripts/setup). A host where
# UML cannot start reports them skipped (exit 77), not passed. About 5 s of boot per guest; `ctest -L hil`.
set(uml_run ${CMAKE_CURRENT_SOURCE_DIR}/uml_run.sh)

# The harness itself: exit code and output pass-through, txqueuelen, two guests at once.
add_test(NAME hil_uml_harness COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/harness_test.sh)
set_tests_properties(hil_uml_harness PROPERTIES LABELS "hil" SKIP_RETURN_CODE 77 TIMEOUT 120 RUN_SERIAL TRUE)

# CanSocket on vcan0 (built here, run only inside the guest; on the host every test in it skips).
add_executable(hil_socketcan_test socketcan_test.cc)
target_link_libraries(hil_socketcan_test PRIVATE tensorhap::socketcan tensorhap_test_malloc_guard GTest::gtest
                      GTest::gtest_main $<BUILD_INTERFACE:tensorhap_warnings>)
add_test(NAME hil_socketcan_test COMMAND ${uml_run} --timeout 120 -- $<TARGET_FILE:hil_socketcan_test>)
set_tests_properties(hil_socketcan_test PROPERTIES LABELS "hil" SKIP_RETURN_CODE 77 TIMEOUT 150 RUN_SERIAL TRUE)

# hil_can_replay: the recording's torque commands against the in-process controller fed with the recording's
# feedback (can_replay.cc); can_loop_test.sh runs it on the host after the startup and garbage guests.
find_package(CLI11 REQUIRED)
add_executable(hil_can_replay can_replay.cc)
target_link_libraries(hil_can_replay PRIVATE tensorhap::daemon_config CLI11::CLI11 tensorhap_warnings)

# The whole loop over CAN: tensorhapd (config/rigs/vcan.toml) against tensorhap-rigsim on vcan0, judged from a
# candump recording (can_loop_guest.sh lists the scenarios).
foreach(scenario startup heartbeat-stop kill-master bus-off garbage)
  add_test(NAME hil_can_${scenario} COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/can_loop_test.sh ${PROJECT_BINARY_DIR}
                                            ${PROJECT_SOURCE_DIR} ${scenario})
  # Alone: each guest runs three busy processes on its one CPU, and anything else running on a shared 2-CPU machine
  # (another guest, the builder's tests) starves them into heartbeat timeouts.
  set_tests_properties(hil_can_${scenario} PROPERTIES LABELS "hil" SKIP_RETURN_CODE 77 TIMEOUT 200
                       RUN_SERIAL TRUE)
endforeach()
