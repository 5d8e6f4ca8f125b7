# CPack: one Debian package for the rig PC (docs/operations.md, "Installing").
#   cmake --build build && (cd build && cpack -G DEB)      ->  build/tensorhap_<version>_amd64.deb
# The package's prefix is /usr (so /usr/bin, /etc/tensorhap, /var/lib/tensorhap, /usr/lib/systemd/system, whatever
# the build tree's CMAKE_INSTALL_PREFIX): CPack installs with DESTDIR into its staging tree (CPACK_SET_DESTDIR), so
# the install-time rules of cmake/DeployInstall.cmake see the prefix /usr.
set(CPACK_GENERATOR "DEB")
set(CPACK_PACKAGE_NAME "tensorhap")
set(CPACK_PACKAGE_VENDOR "tensorhap")
set(CPACK_PACKAGE_CONTACT "tensorhap maintainers <tensorhap@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGE_VERSION "${PROJECT_VERSION}")
set(CPACK_SET_DESTDIR ON)
set(CPACK_INSTALL_PREFIX "/usr")
set(CPACK_PACKAGING_INSTALL_PREFIX "/usr")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
# Executables stripped (static libraries are never stripped by CMake's install): 68 MB -> a few MB.
set(CPACK_STRIP_FILES TRUE)
set(CPACK_DEBIAN_PACKAGE_SECTION "science")
set(CPACK_DEBIAN_PACKAGE_PRIORITY "optional")
# Shared-library dependencies from dpkg-shlibdeps (CHOLMOD, LCM, glib, libwebsockets, zlib, libstdc++ ...), plus what
# the units and maintainer scripts run: ip (tensorhap-can@.service) and a way to create the system user.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "iproute2, systemd | adduser")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "can-utils, liblcm-bin, rt-tests")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "linux-image-rt-amd64")
# conffiles: dpkg keeps an edited /etc/tensorhap/* on upgrade (and asks when the packaged one changed too).
configure_file(${CMAKE_CURRENT_LIST_DIR}/deb/conffiles.in ${CMAKE_CURRENT_BINARY_DIR}/deb/conffiles @ONLY)
foreach(s postinst prerm postrm)
  configure_file(${CMAKE_CURRENT_LIST_DIR}/deb/${s} ${CMAKE_CURRENT_BINARY_DIR}/deb/${s} COPYONLY)
endforeach()
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${CMAKE_CURRENT_BINARY_DIR}/deb/conffiles;${CMAKE_CURRENT_BINARY_DIR}/deb/postinst;${CMAKE_CURRENT_BINARY_DIR}/deb/prerm;${CMAKE_CURRENT_BINARY_DIR}/deb/postrm")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
# The runtime only: no headers, static libraries or CMake package in the rig PC's .deb (deb/strip_dev.cmake).
set(CPACK_PRE_BUILD_SCRIPTS "${CMAKE_CURRENT_LIST_DIR}/deb/strip_dev.cmake")
include(CPack)
