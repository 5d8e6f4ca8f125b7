# drivers/: rig implementations behind rt's Rig interface (rt/device/include/tensorhap/rt/rig.h).
#   sim: the in-process simulated rig (device dynamics + a scripted hand). CAN / CiA 402 arrive with issue 4.
# Drivers depend on rt/ parts; nothing in rt/ depends on a driver.
file(GLOB sim_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/src/*.cc)
if(sim_srcs)
  add_library(tensorhap_rig_sim ${sim_srcs})
  target_include_directories(tensorhap_rig_sim PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/sim/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(tensorhap_rig_sim PUBLIC tensorhap::rt_device PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
else()
  add_library(tensorhap_rig_sim INTERFACE)
  target_include_directories(tensorhap_rig_sim INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/sim/include>)
  target_link_libraries(tensorhap_rig_sim INTERFACE tensorhap::rt_device)
endif()
add_library(tensorhap::rig_sim ALIAS tensorhap_rig_sim)
set_target_properties(tensorhap_rig_sim PROPERTIES EXPORT_NAME rig_sim)
install(TARGETS tensorhap_rig_sim EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})

# canopen: the CANopen master's protocol core for CiA 402 amplifiers (NMT, heartbeat, EMCY, SDO client, CiA 402
# state machine, PDO layouts, unit scaling). Pure and deterministic: no sockets, no clock (time is an argument),
# only the C++ standard library. The SocketCAN layer and the can rig build on it (issue 4).
file(GLOB canopen_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/canopen/src/*.cc)
add_library(tensorhap_canopen ${canopen_srcs})
target_include_directories(tensorhap_canopen PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/canopen/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tensorhap_canopen PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
add_library(tensorhap::canopen ALIAS tensorhap_canopen)
set_target_properties(tensorhap_canopen PROPERTIES EXPORT_NAME canopen)
install(TARGETS tensorhap_canopen EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})

# socketcan: the CAN_RAW socket under the CANopen master (issue 4): non-blocking send/receive with kernel filters,
# error frames feeding a bus-state machine, SO_TIMESTAMPNS and SO_RXQ_OVFL. Depends only on canopen (CanFrame) and
# Linux headers; the host kernel here has no AF_CAN, so it is exercised on vcan0 inside user-mode Linux (tests/hil).
file(GLOB socketcan_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/socketcan/src/*.cc)
add_library(tensorhap_socketcan ${socketcan_srcs})
target_include_directories(tensorhap_socketcan PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/socketcan/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tensorhap_socketcan PUBLIC tensorhap::canopen PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
add_library(tensorhap::socketcan ALIAS tensorhap_socketcan)
set_target_properties(tensorhap_socketcan PROPERTIES EXPORT_NAME socketcan)
install(TARGETS tensorhap_socketcan EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
