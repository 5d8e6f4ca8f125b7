# bridge/: tensorhap-bridge's core (docs/bridge.md). Non-real-time: a reader of tensorhapd's shared-memory telemetry
# and the bank, a publisher of the tensorhap.* LCM types. Links the rt headers it reads (bank, telemetry, the
# TickSample/ContactSample layout) and LCM; nothing from offline/. Nothing under rt/ links this.
add_library(tensorhap_bridge src/patches.cc src/surface.cc src/bridge.cc)
add_library(tensorhap::bridge ALIAS tensorhap_bridge)
target_include_directories(tensorhap_bridge PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(tensorhap_bridge PUBLIC tensorhap::bank tensorhap::rt_controller tensorhap::lcm_types
                      PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
