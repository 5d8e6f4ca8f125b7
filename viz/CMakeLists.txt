# viz/: tensorhap-viz, the browser visualizer (docs/viz.md). A gateway process (LCM or an LCM log -> WebSocket,
# libwebsockets) that also serves the page from viz/web, with three.js bundled from npm into the build output so the
# page works offline. Nothing else in the tree depends on anything here.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LWS REQUIRED IMPORTED_TARGET libwebsockets)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
if(NOT TARGET tensorhap::lcm_types)
  message(FATAL_ERROR "viz/ needs tensorhap::lcm_types from msg/ (add_subdirectory(msg) before viz)")
endif()

# The non-network parts (encoding, cache and per-browser outboxes, log playback): a library so the unit tests link it.
add_library(tensorhap_viz_core src/encode.cc src/hub.cc src/log_player.cc)
add_library(tensorhap::viz_core ALIAS tensorhap_viz_core)
target_include_directories(tensorhap_viz_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(tensorhap_viz_core PUBLIC tensorhap::lcm_types
                      PRIVATE nlohmann_json::nlohmann_json $<BUILD_INTERFACE:tensorhap_warnings>)

# The page: viz/web's files and three.js's module build, copied into www/ next to the binary. npm runs only when
# package.json or the lock changes (a stamp file), `npm ci --offline` first (see web/npm_ci.cmake).
find_program(NPM npm)
set(TENSORHAP_VIZ_WWW ${CMAKE_CURRENT_BINARY_DIR}/www)
set(_npm_stamp ${CMAKE_CURRENT_BINARY_DIR}/npm/.stamp)
add_custom_command(OUTPUT ${_npm_stamp}
                   COMMAND ${CMAKE_COMMAND} -DNPM=${NPM} -DSRC=${CMAKE_CURRENT_SOURCE_DIR}/web
                           -DWORK=${CMAKE_CURRENT_BINARY_DIR}/npm -DWWW=${TENSORHAP_VIZ_WWW} -DSTAMP=${_npm_stamp}
                           -P ${CMAKE_CURRENT_SOURCE_DIR}/web/npm_ci.cmake
                   DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/package.json ${CMAKE_CURRENT_SOURCE_DIR}/web/package-lock.json
                           ${CMAKE_CURRENT_SOURCE_DIR}/web/npm_ci.cmake
                   COMMENT "npm ci (viz/web): three.js into ${TENSORHAP_VIZ_WWW}/three"
                   VERBATIM)
set(_page_files index.html viz.js plot.js style.css)
set(_page_out "")
foreach(f IN LISTS _page_files)
  add_custom_command(OUTPUT ${TENSORHAP_VIZ_WWW}/${f}
                     COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/web/${f} ${TENSORHAP_VIZ_WWW}/${f}
                     DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/web/${f} VERBATIM)
  list(APPEND _page_out ${TENSORHAP_VIZ_WWW}/${f})
endforeach()
add_custom_target(tensorhap_viz_www ALL DEPENDS ${_npm_stamp} ${_page_out})
# The browser test's driver (playwright-core, a devDependency) is installed by the same npm ci.
set(TENSORHAP_VIZ_NODE_MODULES ${CMAKE_CURRENT_BINARY_DIR}/npm/node_modules CACHE INTERNAL "")

add_executable(tensorhap-viz src/main.cc src/server.cc)
target_compile_definitions(tensorhap-viz PRIVATE TENSORHAP_VIZ_WWW="${TENSORHAP_VIZ_WWW}")
target_link_libraries(tensorhap-viz PRIVATE tensorhap::viz_core PkgConfig::LWS CLI11::CLI11 Threads::Threads
                      $<BUILD_INTERFACE:tensorhap_warnings>)
add_dependencies(tensorhap-viz tensorhap_viz_www)
install(TARGETS tensorhap-viz RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# The page next to the installed binary's data (tensorhap-viz.service passes --www <datadir>/tensorhap/www).
install(DIRECTORY ${TENSORHAP_VIZ_WWW}/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tensorhap/www)
