# Installs viz/web's npm packages into the build tree and copies three.js's module build into the page's output
# directory, so the page loads with no network. Run by viz/CMakeLists.txt as
#   cmake -DNPM=... -DSRC=viz/web -DWORK=<build>/viz/npm -DWWW=<build>/viz/www -DSTAMP=... -P npm_ci.cmake
# `npm ci --offline` first: a machine whose npm cache is warm builds without any network; a cold cache falls back
# to the registry.
if(NOT NPM)
  message(FATAL_ERROR "tensorhap-viz needs npm to bundle three.js into its page: install Node.js with npm "
                      "(scripts/setup installs nodejs), then configure again")
endif()
file(MAKE_DIRECTORY ${WORK})
file(COPY ${SRC}/package.json ${SRC}/package-lock.json DESTINATION ${WORK})
set(_args ci --no-audit --no-fund --loglevel=error)
execute_process(COMMAND ${NPM} ${_args} --offline WORKING_DIRECTORY ${WORK} RESULT_VARIABLE rc
                OUTPUT_QUIET ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(STATUS "npm ci --offline failed (cold npm cache?); trying the registry")
  execute_process(COMMAND ${NPM} ${_args} WORKING_DIRECTORY ${WORK} RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "npm ci in ${WORK} failed (no network and no npm cache?):\n${err}")
  endif()
endif()
set(_three ${WORK}/node_modules/three)
if(NOT EXISTS ${_three}/build/three.module.js)
  message(FATAL_ERROR "npm ci did not produce ${_three}/build/three.module.js")
endif()
file(REMOVE_RECURSE ${WWW}/three)
file(MAKE_DIRECTORY ${WWW}/three)
# three.module.js imports ./three.core.js; the WebGPU builds are not used.
file(COPY ${_three}/build/three.module.js ${_three}/build/three.core.js ${_three}/LICENSE DESTINATION ${WWW}/three)
file(COPY ${_three}/examples/jsm/controls/OrbitControls.js DESTINATION ${WWW}/three/addons/controls)
file(TOUCH ${STAMP})
