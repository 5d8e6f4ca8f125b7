# ctest -L format: fails listing every C++ file clang-format would change.
file(GLOB_RECURSE files ${SRC}/rt/*.h ${SRC}/rt/*.cc ${SRC}/offline/*.h ${SRC}/offline/*.cc ${SRC}/drivers/*.h
     ${SRC}/drivers/*.cc ${SRC}/tests/*.h ${SRC}/tests/*.cc ${SRC}/bridge/*.h ${SRC}/bridge/*.cc ${SRC}/apps/*.h
     ${SRC}/apps/*.cc ${SRC}/viz/*.h ${SRC}/viz/*.cc)
set(bad "")
foreach(f IN LISTS files)
  execute_process(COMMAND ${CLANG_FORMAT} --dry-run -Werror --style=file ${f} RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(NOT rc EQUAL 0)
    list(APPEND bad ${f})
  endif()
endforeach()
if(bad)
  string(REPLACE ";" "\n  " bad "${bad}")
  message(FATAL_ERROR "clang-format would change (run scripts/format):\n  ${bad}")
endif()
list(LENGTH files n)
message(STATUS "format_check: ${n} files clean")
