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

# rigsim: the simulated CiA 402 amplifiers on the far side of the bus (NMT slave, heartbeat, SDO server, PDOs,
# the drive state machine, EMCY, fault injection) driving the sim rig's dynamics. Transport-agnostic: frames in
# and out, time as an argument; apps/rigsim puts it on a SocketCAN interface. Reuses tensorhap::canopen's
# constants and layouts so master and slave agree by construction.
file(GLOB rigsim_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/rigsim/src/*.cc)
add_library(tensorhap_rigsim ${rigsim_srcs})
target_include_directories(tensorhap_rigsim PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/rigsim/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tensorhap_rigsim PUBLIC tensorhap::canopen tensorhap::rig_sim
                      PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
add_library(tensorhap::rigsim ALIAS tensorhap_rigsim)
set_target_properties(tensorhap_rigsim PROPERTIES EXPORT_NAME rigsim)
install(TARGETS tensorhap_rigsim EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})

# can: the CANopen master for CiA 402 torque amplifiers (start-up with read-back, cyclic PDO/SYNC, heartbeats,
# EMCY, latched faults; pure, time as an argument), the transport interface with an in-memory bus, and the `can`
# rig on top (rt's Rig interface). The SocketCAN transport is built where the SocketCAN layer is.
add_library(tensorhap_can_master ${CMAKE_CURRENT_SOURCE_DIR}/can/src/master.cc ${CMAKE_CURRENT_SOURCE_DIR}/can/src/memory_bus.cc)
target_include_directories(tensorhap_can_master PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/can/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tensorhap_can_master PUBLIC tensorhap::canopen PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)
add_library(tensorhap::can_master ALIAS tensorhap_can_master)
set_target_properties(tensorhap_can_master PROPERTIES EXPORT_NAME can_master)

set(rig_can_srcs ${CMAKE_CURRENT_SOURCE_DIR}/can/src/can_rig.cc)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/can/src/socketcan_transport.cc)
  list(APPEND rig_can_srcs ${CMAKE_CURRENT_SOURCE_DIR}/can/src/socketcan_transport.cc)
endif()
add_library(tensorhap_rig_can ${rig_can_srcs})
target_link_libraries(tensorhap_rig_can PUBLIC tensorhap::can_master tensorhap::rt_device
                      PRIVATE tensorhap::socketcan $<BUILD_INTERFACE:tensorhap_warnings>)
add_library(tensorhap::rig_can ALIAS tensorhap_rig_can)
set_target_properties(tensorhap_rig_can PROPERTIES EXPORT_NAME rig_can)
install(TARGETS tensorhap_can_master tensorhap_rig_can EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
