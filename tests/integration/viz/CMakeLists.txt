# tensorhap-viz's process tests (docs/viz.md, "Tests"). The log they replay comes from tensorhap-viz-mklog: a real
# bank (the bundled liver, built in-process) pressed by a probe, written with lcm::LogFile on the four channels.
if(NOT TARGET tensorhap-viz)
  return()
endif()
find_package(CLI11 REQUIRED)
add_executable(tensorhap-viz-mklog make_viz_log.cc)
target_compile_definitions(tensorhap-viz-mklog PRIVATE TENSORHAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(tensorhap-viz-mklog PRIVATE tensorhap::builder tensorhap::bank tensorhap::lcm_types CLI11::CLI11
                      $<BUILD_INTERFACE:tensorhap_warnings>)

set(_artifacts ${PROJECT_BINARY_DIR}/test-artifacts)

# Arguments, ports and log files: one-line errors and exit 1; SIGTERM ends a healthy gateway with 0.
add_test(NAME viz_cli_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/viz_cli_test.sh $<TARGET_FILE:tensorhap-viz>
                                   $<TARGET_FILE:tensorhap-viz-mklog> ${_artifacts}/viz_cli)
set_tests_properties(viz_cli_test PROPERTIES LABELS "integration" TIMEOUT 120)

# Live on udpm inside a private network namespace the test makes (unshare -n): lcm-logplayer as the real peer, then
# tensorhap-viz-mklog --publish for publisher -> gateway -> client latency. Exit 77 (skipped) without unshare.
find_program(LCM_LOGPLAYER lcm-logplayer)
find_program(NODE node)
if(LCM_LOGPLAYER AND NODE)
  add_test(NAME viz_udpm_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/viz_udpm_test.sh $<TARGET_FILE:tensorhap-viz>
                                      $<TARGET_FILE:tensorhap-viz-mklog> ${_artifacts}/viz_udpm)
  set_tests_properties(viz_udpm_test PROPERTIES LABELS "integration" TIMEOUT 120 SKIP_RETURN_CODE 77)
endif()

# A client that stops reading (4 kB receive window, never reads) next to a normal one: the normal one keeps the log's
# full draw rate, and the stalled one's draws are coalesced, not queued.
if(NODE)
  add_test(NAME viz_slow_client_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/viz_slow_client_test.sh
                                             $<TARGET_FILE:tensorhap-viz> $<TARGET_FILE:tensorhap-viz-mklog>
                                             ${_artifacts}/viz_slow_client)
  set_tests_properties(viz_slow_client_test PROPERTIES LABELS "integration" TIMEOUT 120)
endif()

# The page in headless Chromium (Debian's, driven by playwright-core from viz/web's devDependencies) against a
# replayed log: the organ on the canvas, the displayed force against the log, a late browser's snapshot, the fault
# banner; screenshots in test-artifacts/.
find_program(CHROMIUM chromium)
if(NODE AND CHROMIUM)
  add_test(NAME viz_browser_test
           COMMAND ${NODE} ${CMAKE_CURRENT_SOURCE_DIR}/viz_browser_test.mjs --viz $<TARGET_FILE:tensorhap-viz>
                   --mklog $<TARGET_FILE:tensorhap-viz-mklog> --chromium ${CHROMIUM}
                   --node-modules ${TENSORHAP_VIZ_NODE_MODULES} --out ${_artifacts})
  # The two browser tests never run together: each renders WebGL on the CPU (SwiftShader), and two of them with the
# live session's real-time loop are more than two cores give a frame rate to check against.
set_tests_properties(viz_browser_test PROPERTIES LABELS "integration;browser" TIMEOUT 180 RESOURCE_LOCK browser)
else()
  message(STATUS "viz_browser_test: needs node and chromium (scripts/setup installs them); not added")
endif()

# End to end, live: tensorhapd (sim rig, bundled liver) -> tensorhap-bridge -> udpm (private network namespace) ->
# tensorhap-viz -> headless Chromium, checked against lcm-logger's recording of the same session; prints the latency
# from the tick to the browser frame.
find_program(LCM_LOGGER lcm-logger)
if(NODE AND CHROMIUM AND LCM_LOGGER AND TARGET tensorhap-bridge)
  add_test(NAME viz_e2e_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/viz_e2e_test.sh ${PROJECT_BINARY_DIR}
                                     ${PROJECT_SOURCE_DIR})
  set_tests_properties(viz_e2e_test PROPERTIES LABELS "integration;browser" TIMEOUT 180 SKIP_RETURN_CODE 77
                     RESOURCE_LOCK browser)
endif()
