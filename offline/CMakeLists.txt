# offline/: mesh readers and checks, FEM assembly, scene, the bank builder and the tensorhap-build tool.
# Layers, each a target that links only the ones before it:
#   util -> mesh -> fem -> scene -> builder -> tensorhap-build
# The builder writes banks through tensorhap::bank (rt/bank); nothing in rt/ depends on anything here.
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
find_package(CHOLMOD REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(ZLIB REQUIRED)

# th_offline_lib(<layer> DEPS <public deps> PRIVATE_DEPS <private deps>): sources are src/<layer>/*.cc.
function(th_offline_lib layer)
  cmake_parse_arguments(L "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/${layer}/*.cc)
  add_library(tensorhap_${layer} ${srcs})
  add_library(tensorhap::${layer} ALIAS tensorhap_${layer})
  set_target_properties(tensorhap_${layer} PROPERTIES EXPORT_NAME ${layer})
  target_include_directories(tensorhap_${layer} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(tensorhap_${layer} PUBLIC ${L_DEPS} PRIVATE ${L_PRIVATE_DEPS} $<BUILD_INTERFACE:tensorhap_warnings>)
  target_compile_definitions(tensorhap_${layer} PRIVATE TENSORHAP_VERSION="${PROJECT_VERSION}")
  install(TARGETS tensorhap_${layer} EXPORT tensorhapTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
endfunction()

th_offline_lib(util    DEPS Eigen3::Eigen)
th_offline_lib(mesh    DEPS tensorhap::util Eigen3::Eigen PRIVATE_DEPS ZLIB::ZLIB)
th_offline_lib(fem     DEPS tensorhap::mesh Eigen3::Eigen PRIVATE_DEPS ZLIB::ZLIB)
th_offline_lib(scene   DEPS tensorhap::fem tensorhap::mesh tensorhap::bank PRIVATE_DEPS tomlplusplus::tomlplusplus)
th_offline_lib(builder DEPS tensorhap::scene tensorhap::fem tensorhap::bank Threads::Threads PRIVATE_DEPS CHOLMOD::CHOLMOD)

add_executable(tensorhap-build tools/tensorhap_build.cc)
target_link_libraries(tensorhap-build PRIVATE tensorhap::builder $<BUILD_INTERFACE:tensorhap_warnings>)
target_compile_definitions(tensorhap-build PRIVATE TENSORHAP_VERSION="${PROJECT_VERSION}")
install(TARGETS tensorhap-build RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
