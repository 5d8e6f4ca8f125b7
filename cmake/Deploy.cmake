# Deployment on a rig PC (docs/operations.md): systemd units, the default configuration, tmpfiles/sysusers, the udev
# rule for /dev/cpu_dma_latency and the docs. The units name absolute paths (ExecStart=, EnvironmentFile=), so they
# are configured at install time from the prefix in effect then: `cmake --install --prefix /usr` and CPack (prefix
# /usr) get /usr/bin/tensorhapd, /etc/tensorhap and /var/lib/tensorhap; any other prefix P gets P/bin, P/etc/tensorhap
# and P/var/lib/tensorhap. The rules are in cmake/DeployInstall.cmake.
set(TENSORHAP_SYSTEMD_UNITDIR "lib/systemd/system" CACHE STRING
    "Where the systemd units are installed (a relative path is under CMAKE_INSTALL_PREFIX)")
set(TENSORHAP_SYSTEMD_LIBDIR "lib" CACHE STRING
    "Where sysusers.d/, tmpfiles.d/ and udev/rules.d/ are installed (a relative path is under CMAKE_INSTALL_PREFIX)")

install(CODE "
set(TH_SRC \"${PROJECT_SOURCE_DIR}\")
set(TH_WORK \"${PROJECT_BINARY_DIR}/deploy-install\")
set(TH_UNITDIR \"${TENSORHAP_SYSTEMD_UNITDIR}\")
set(TH_SYSTEMD_LIBDIR \"${TENSORHAP_SYSTEMD_LIBDIR}\")
set(TH_BINDIR_REL \"${CMAKE_INSTALL_BINDIR}\")
set(TH_DATADIR_REL \"${CMAKE_INSTALL_DATADIR}\")
set(TH_DOCDIR_REL \"${CMAKE_INSTALL_DOCDIR}\")
include(\"${PROJECT_SOURCE_DIR}/cmake/DeployInstall.cmake\")
")
