# Runs at install time (cmake --install, CPack), included from the install(CODE) in cmake/Deploy.cmake, with
# CMAKE_INSTALL_PREFIX the install-time prefix. file(INSTALL) honours DESTDIR, so `DESTDIR=/tmp/root cmake --install
# build --prefix /usr` writes /tmp/root/etc/tensorhap and touches nothing outside /tmp/root.
set(_p "${CMAKE_INSTALL_PREFIX}")
if(_p STREQUAL "/usr")
  set(_etc "/etc")
  set(_var "/var")
else()
  set(_etc "${_p}/etc")
  set(_var "${_p}/var")
endif()
macro(_th_abs out rel)
  if(IS_ABSOLUTE "${rel}")
    set(${out} "${rel}")
  else()
    set(${out} "${_p}/${rel}")
  endif()
endmacro()
_th_abs(TH_BINDIR "${TH_BINDIR_REL}")
_th_abs(_datadir "${TH_DATADIR_REL}")
_th_abs(TH_DOCDIR "${TH_DOCDIR_REL}")
_th_abs(_unitdir "${TH_UNITDIR}")
_th_abs(_sdlib "${TH_SYSTEMD_LIBDIR}")
set(TH_DATADIR "${_datadir}/tensorhap")
set(TH_CONFDIR "${_etc}/tensorhap")
set(TH_STATEDIR "${_var}/lib/tensorhap")

set(_units tensorhapd.service tensorhap-bank.service tensorhap-bridge.service tensorhap-viz.service tensorhap.target
           tensorhap-can@.service)
set(_unit_files "")
foreach(u IN LISTS _units)
  configure_file("${TH_SRC}/systemd/${u}.in" "${TH_WORK}/${u}" @ONLY)
  list(APPEND _unit_files "${TH_WORK}/${u}")
endforeach()
file(INSTALL DESTINATION "${_unitdir}" TYPE FILE FILES ${_unit_files})

configure_file("${TH_SRC}/systemd/tensorhap.tmpfiles.conf.in" "${TH_WORK}/tmpfiles/tensorhap.conf" @ONLY)
file(INSTALL DESTINATION "${_sdlib}/tmpfiles.d" TYPE FILE FILES "${TH_WORK}/tmpfiles/tensorhap.conf")
file(INSTALL DESTINATION "${_sdlib}/sysusers.d" TYPE FILE FILES "${TH_SRC}/systemd/tensorhap.sysusers.conf"
     RENAME tensorhap.conf)
file(INSTALL DESTINATION "${_sdlib}/udev/rules.d" TYPE FILE FILES "${TH_SRC}/systemd/60-tensorhap.rules")
file(INSTALL DESTINATION "${TH_DATADIR}/systemd" TYPE FILE FILES "${TH_SRC}/systemd/80-tensorhap-can0.network")

# The default configuration (conffiles in the .deb): the simulated rig, and what the units run.
configure_file("${TH_SRC}/systemd/tensorhap.env.in" "${TH_WORK}/tensorhap.env" @ONLY)
file(INSTALL DESTINATION "${TH_CONFDIR}" TYPE FILE FILES "${TH_WORK}/tensorhap.env")
file(INSTALL DESTINATION "${TH_CONFDIR}" TYPE FILE FILES "${TH_SRC}/config/rigs/sim.toml" RENAME rig.toml)

file(INSTALL DESTINATION "${TH_DOCDIR}" TYPE FILE
     FILES "${TH_SRC}/README.md" "${TH_SRC}/docs/operations.md" "${TH_SRC}/docs/config.md" "${TH_SRC}/docs/can.md"
           "${TH_SRC}/docs/bridge.md" "${TH_SRC}/docs/viz.md" "${TH_SRC}/docs/ARCHITECTURE.md")
