# msg/: the LCM types of package `tensorhap` (the .lcm files are the source of truth, see msg/README.md).
# tensorhap::lcm_types is an INTERFACE library: linking it puts the lcm-gen'd C++ headers (generated at build time
# into the build tree, never committed) and LCM itself (pkg-config `lcm`, which pulls glib) on the consumer.
# Only non-real-time code links it: rt/ must never see LCM or glib.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LCM REQUIRED IMPORTED_TARGET lcm)
find_program(LCM_GEN lcm-gen REQUIRED)

set(TENSORHAP_LCM_FILES
    ${CMAKE_CURRENT_SOURCE_DIR}/tool_info_t.lcm
    ${CMAKE_CURRENT_SOURCE_DIR}/load_t.lcm
    ${CMAKE_CURRENT_SOURCE_DIR}/surface_rest_t.lcm
    ${CMAKE_CURRENT_SOURCE_DIR}/draw_t.lcm
    ${CMAKE_CURRENT_SOURCE_DIR}/surface_patch_t.lcm)
set(_lcm_cpp_dir ${CMAKE_CURRENT_BINARY_DIR}/cpp)
set(_lcm_hpp "")
foreach(_f IN LISTS TENSORHAP_LCM_FILES)
  get_filename_component(_n ${_f} NAME_WE)
  list(APPEND _lcm_hpp ${_lcm_cpp_dir}/tensorhap/${_n}.hpp)
endforeach()
add_custom_command(OUTPUT ${_lcm_hpp}
                   COMMAND ${CMAKE_COMMAND} -E make_directory ${_lcm_cpp_dir}
                   COMMAND ${LCM_GEN} --cpp --cpp-hpath ${_lcm_cpp_dir} ${TENSORHAP_LCM_FILES}
                   DEPENDS ${TENSORHAP_LCM_FILES}
                   COMMENT "lcm-gen --cpp: tensorhap LCM types"
                   VERBATIM)
add_custom_target(tensorhap_lcm_gen DEPENDS ${_lcm_hpp})

add_library(tensorhap_lcm_types INTERFACE)
add_library(tensorhap::lcm_types ALIAS tensorhap_lcm_types)
add_dependencies(tensorhap_lcm_types tensorhap_lcm_gen)
# SYSTEM: the generated code is not ours and trips -Wshadow/-Wpedantic in places.
target_include_directories(tensorhap_lcm_types SYSTEM INTERFACE $<BUILD_INTERFACE:${_lcm_cpp_dir}>)
target_link_libraries(tensorhap_lcm_types INTERFACE PkgConfig::LCM)

# The Java types for lcm-spy (docs/bridge.md). Not built by default: it needs a JDK and liblcm-java
# (/usr/share/java/lcm.jar). `cmake --build BUILD --target lcm_java_types` → BUILD/msg/tensorhap_lcm_types.jar;
# then `CLASSPATH=BUILD/msg/tensorhap_lcm_types.jar lcm-spy`.
find_program(JAVAC javac)
find_program(JAR jar)
find_file(LCM_JAR lcm.jar PATHS /usr/share/java NO_DEFAULT_PATH)
if(JAVAC AND JAR AND LCM_JAR)
  set(_java_dir ${CMAKE_CURRENT_BINARY_DIR}/java)
  set(_java_jar ${CMAKE_CURRENT_BINARY_DIR}/tensorhap_lcm_types.jar)
  add_custom_command(OUTPUT ${_java_jar}
                     COMMAND ${CMAKE_COMMAND} -E rm -rf ${_java_dir}
                     COMMAND ${CMAKE_COMMAND} -E make_directory ${_java_dir}/src ${_java_dir}/classes
                     COMMAND ${LCM_GEN} --java --jpath ${_java_dir}/src ${TENSORHAP_LCM_FILES}
                     COMMAND ${CMAKE_COMMAND} -DJAVAC=${JAVAC} -DLCM_JAR=${LCM_JAR} -DSRC=${_java_dir}/src
                             -DOUT=${_java_dir}/classes -P ${CMAKE_CURRENT_SOURCE_DIR}/javac.cmake
                     COMMAND ${JAR} cf ${_java_jar} -C ${_java_dir}/classes .
                     DEPENDS ${TENSORHAP_LCM_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/javac.cmake
                     COMMENT "lcm-gen --java + javac: tensorhap_lcm_types.jar for lcm-spy"
                     VERBATIM)
  add_custom_target(lcm_java_types DEPENDS ${_java_jar})
endif()
