# drivers/: rig implementations behind rt's Rig interface (rt/device/include/tensorhap/rt/rig.h), and the CAN stack
# under the can rig. Drivers depend on rt/ parts; nothing in rt/ depends on a driver.

# th_driver(<name> <export name> SOURCES ... [INCLUDE dir] [PUBLIC libs...] [PRIVATE libs...]): a static library
# tensorhap_<name>, aliased tensorhap::<export name>, exported and installed.
function(th_driver name export)
  cmake_parse_arguments(D "" "INCLUDE" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(tensorhap_${name} ${D_SOURCES})
  if(D_INCLUDE)
    target_include_directories(tensorhap_${name} PUBLIC
      $<BUILD_INTERFACE:${D_INCLUDE}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  endif()
  target_link_libraries(tensorhap_${name} PUBLIC ${D_PUBLIC} PRIVATE ${D_PRIVATE} $<BUILD_INTERFACE:tensorhap_warnings>)
  add_library(tensorhap::${export} ALIAS tensorhap_${name})
  set_target_properties(tensorhap_${name} PROPERTIES EXPORT_NAME ${export})
  install(TARGETS tensorhap_${name} EXPORT tensorhapTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

set(d ${CMAKE_CURRENT_SOURCE_DIR})

# sim: the in-process simulated rig (device dynamics + a scripted hand).
file(GLOB sim_srcs CONFIGURE_DEPENDS ${d}/sim/src/*.cc)
th_driver(rig_sim rig_sim SOURCES ${sim_srcs} INCLUDE ${d}/sim/include PUBLIC tensorhap::rt_device)

# canopen: the CANopen master's protocol core for CiA 402 amplifiers (NMT, heartbeat, EMCY, SDO client, CiA 402
# state machine, PDO layouts, unit scaling). Pure and deterministic: no sockets, no clock (time is an argument),
# only the C++ standard library.
file(GLOB canopen_srcs CONFIGURE_DEPENDS ${d}/canopen/src/*.cc)
th_driver(canopen canopen SOURCES ${canopen_srcs} INCLUDE ${d}/canopen/include)

# socketcan: the CAN_RAW socket under the CANopen master: non-blocking send/receive with kernel filters, error
# frames feeding a bus-state machine, SO_TIMESTAMPNS and SO_RXQ_OVFL. Depends only on canopen (CanFrame) and Linux
# headers; the host kernel here has no AF_CAN, so it is exercised on vcan0 inside user-mode Linux (tests/hil).
file(GLOB socketcan_srcs CONFIGURE_DEPENDS ${d}/socketcan/src/*.cc)
th_driver(socketcan socketcan SOURCES ${socketcan_srcs} INCLUDE ${d}/socketcan/include PUBLIC tensorhap::canopen)

# rigsim: the simulated CiA 402 amplifiers on the far side of the bus (NMT slave, heartbeat, SDO server, PDOs,
# the drive state machine, EMCY, fault injection) driving the sim rig's dynamics. Transport-agnostic: frames in
# and out, time as an argument; apps/rigsim puts it on a SocketCAN interface. Reuses tensorhap::canopen's
# constants and layouts so master and slave agree by construction.
file(GLOB rigsim_srcs CONFIGURE_DEPENDS ${d}/rigsim/src/*.cc)
th_driver(rigsim rigsim SOURCES ${rigsim_srcs} INCLUDE ${d}/rigsim/include
          PUBLIC tensorhap::canopen tensorhap::rig_sim)

# can: the CANopen master for CiA 402 torque amplifiers (start-up with read-back, cyclic PDO/SYNC, heartbeats,
# EMCY, latched faults; pure, time as an argument) with the transport interface and an in-memory bus; and the
# `can` rig on top (rt's Rig interface), with the SocketCAN transport.
th_driver(can_master can_master SOURCES ${d}/can/src/master.cc ${d}/can/src/memory_bus.cc INCLUDE ${d}/can/include
          PUBLIC tensorhap::canopen)
th_driver(rig_can rig_can SOURCES ${d}/can/src/can_rig.cc ${d}/can/src/socketcan_transport.cc
          PUBLIC tensorhap::can_master tensorhap::rt_device PRIVATE tensorhap::socketcan)
