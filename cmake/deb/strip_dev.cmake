# CPACK_PRE_BUILD_SCRIPTS: run by CPack on its staging tree before it makes the .deb. The rig PC's package is the
# runtime: the headers, static libraries and CMake package config (`cmake --install` keeps them, for
# find_package(tensorhap)) are left out of it.
file(GLOB_RECURSE _dev LIST_DIRECTORIES false "${CPACK_TEMPORARY_INSTALL_DIRECTORY}/*.a")
file(GLOB _cmake_dirs LIST_DIRECTORIES true "${CPACK_TEMPORARY_INSTALL_DIRECTORY}/*/lib/cmake/tensorhap"
     "${CPACK_TEMPORARY_INSTALL_DIRECTORY}/*/include/tensorhap")
file(GLOB _include_dirs LIST_DIRECTORIES true "${CPACK_TEMPORARY_INSTALL_DIRECTORY}/*/include"
     "${CPACK_TEMPORARY_INSTALL_DIRECTORY}/*/lib/cmake")
if(_dev OR _cmake_dirs)
  file(REMOVE ${_dev})
  file(REMOVE_RECURSE ${_cmake_dirs})
endif()
foreach(d IN LISTS _include_dirs)
  file(GLOB _left "${d}/*")
  if(NOT _left)
    file(REMOVE_RECURSE "${d}")
  endif()
endforeach()
