# Deployment tests (docs/operations.md): the notify/watchdog supervisor, the systemd units (systemd-analyze verify
# and security), tensorhapd under a fake systemd notify socket, and the .deb in a scratch root. Label `deploy`.
th_test(notify_supervisor_test SOURCES notify_supervisor_test.cc LIBS tensorhap::daemon_notify Threads::Threads
        LABELS "unit;deploy")

# The units as installed (cmake/DeployInstall.cmake into a scratch prefix): verify clean, exposure thresholds,
# required settings. TENSORHAPD_EXPOSURE is the figure docs/operations.md states: a unit change that raises it fails.
add_test(NAME deploy_units COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/units.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_units PROPERTIES LABELS "unit;deploy" TIMEOUT 60 SKIP_RETURN_CODE 77
                     ENVIRONMENT "TENSORHAPD_EXPOSURE=1.6;OTHER_EXPOSURE=2.0")

# The real tensorhapd on the simulated rig with NOTIFY_SOCKET and WATCHDOG_USEC: READY=1 after start, WATCHDOG=1
# repeatedly, STOPPING=1 at the end.
find_package(Python3 COMPONENTS Interpreter)
add_test(NAME deploy_notify COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/notify_integration.py
                                    ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_notify PROPERTIES LABELS "integration;deploy" TIMEOUT 60)

# cpack -G DEB on the built tree, then the package in a scratch root with dpkg --root: layout, control fields,
# maintainer scripts (user, group, state dirs inside the root only), the installed tensorhapd --check-config, a
# conffile kept across a reinstall, purge. Needs every installed target built (`cmake --build` of all).
add_test(NAME deploy_package COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_package PROPERTIES LABELS "deploy" TIMEOUT 300 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)

# The unit's capabilities (CAP_SYS_NICE CAP_IPC_LOCK) are enough for the loop's real-time set-up as an unprivileged
# user, and each is needed (setpriv/prlimit stand in for systemd; needs root to drop privileges, else skipped).
add_test(NAME deploy_caps COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/caps.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_caps PROPERTIES LABELS "integration;deploy" TIMEOUT 60 SKIP_RETURN_CODE 77)
