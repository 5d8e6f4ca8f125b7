# apps/: the processes that put the parts together. Nothing in rt/, offline/ or drivers/ depends on anything here.
find_package(tomlplusplus REQUIRED)

# tensorhapd's configuration loader: rig files (config/rigs/*.toml) and the [[tool]] tables of scene files.
# Not real-time: it runs before the loop starts and throws ConfigError.
add_library(tensorhap_daemon_config tensorhapd/config.cc)
add_library(tensorhap::daemon_config ALIAS tensorhap_daemon_config)
set_target_properties(tensorhap_daemon_config PROPERTIES EXPORT_NAME daemon_config)
target_include_directories(tensorhap_daemon_config PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(tensorhap_daemon_config PUBLIC tensorhap::rt_controller tensorhap::rig_sim tensorhap::rig_can
                      PRIVATE tomlplusplus::tomlplusplus $<BUILD_INTERFACE:tensorhap_warnings>)

# systemd's notify protocol and the watchdog supervisor (non-RT; docs/operations.md). A library so that
# tests/deploy can drive the supervisor logic with a fake counter and notifier.
add_library(tensorhap_daemon_notify STATIC tensorhapd/notify.cc)
add_library(tensorhap::daemon_notify ALIAS tensorhap_daemon_notify)
target_include_directories(tensorhap_daemon_notify PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(tensorhap_daemon_notify PUBLIC Threads::Threads PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)

# The daemon. Links offline's util layer only for SHA-256 (the bank staleness check); nothing else from offline/.
find_package(CLI11 REQUIRED)
add_executable(tensorhapd tensorhapd/main.cc)
target_link_libraries(tensorhapd PRIVATE tensorhap::daemon_config tensorhap::util CLI11::CLI11
                      tensorhap::daemon_notify $<BUILD_INTERFACE:tensorhap_warnings>)
install(TARGETS tensorhapd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

# tensorhap-rigsim: simulated CiA 402 amplifiers (drivers/rigsim) on a SocketCAN interface, configured from the same
# rig file (tensorhapd's parser for the device and [rig.sim]; [rig.can] read in apps/rigsim). The config part is a
# library so that tests can check it; the program needs the SocketCAN layer.
add_library(tensorhap_rigsim_config rigsim/rigsim_config.cc)
target_include_directories(tensorhap_rigsim_config PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(tensorhap_rigsim_config PUBLIC tensorhap::daemon_config tensorhap::rigsim
                      PRIVATE tomlplusplus::tomlplusplus $<BUILD_INTERFACE:tensorhap_warnings>)
if(TARGET tensorhap_socketcan)
  add_executable(tensorhap-rigsim rigsim/main.cc)
  target_link_libraries(tensorhap-rigsim PRIVATE tensorhap_rigsim_config tensorhap::socketcan CLI11::CLI11
                        $<BUILD_INTERFACE:tensorhap_warnings>)
  install(TARGETS tensorhap-rigsim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()

# tensorhap-bridge: tensorhapd's telemetry -> LCM (docs/bridge.md). Non-real-time, its own process. Reads the rig
# and scene files with tensorhapd's parser, and links offline's util only for SHA-256 of the bank (load_t).
add_executable(tensorhap-bridge bridge/main.cc)
target_link_libraries(tensorhap-bridge PRIVATE tensorhap::bridge tensorhap::daemon_config tensorhap::util
                      CLI11::CLI11 $<BUILD_INTERFACE:tensorhap_warnings>)
install(TARGETS tensorhap-bridge RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
