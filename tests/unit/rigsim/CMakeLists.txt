# Every <unit>_test.cc here is its own test binary rigsim_<unit>_test, labelled "unit". All link the malloc guard
# so each can prove that per-frame handling allocates nothing. config_test checks tensorhap-rigsim's config
# (apps/rigsim) and links that library too.
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  if(n STREQUAL "config_test")
    if(TARGET tensorhap_rigsim_config)
      th_test(rigsim_${n} SOURCES ${t} LIBS tensorhap_rigsim_config tensorhap_test_malloc_guard)
    endif()
  else()
    th_test(rigsim_${n} SOURCES ${t} LIBS tensorhap::rigsim tensorhap_test_malloc_guard)
  endif()
endforeach()

# The program itself: one-line failures on any kernel (label integration), and a smoke run on vcan0 inside
# user-mode Linux (label hil; skipped with 77 where tests/hil/uml_run.sh cannot start a guest).
if(TARGET tensorhap-rigsim)
  add_test(NAME rigsim_cli_errors COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_errors.sh $<TARGET_FILE:tensorhap-rigsim>
                                          ${PROJECT_SOURCE_DIR})
  set_tests_properties(rigsim_cli_errors PROPERTIES LABELS "integration" TIMEOUT 60)
  add_test(NAME rigsim_uml_smoke COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/uml_smoke.sh $<TARGET_FILE:tensorhap-rigsim>
                                         ${PROJECT_SOURCE_DIR})
  set_tests_properties(rigsim_uml_smoke PROPERTIES LABELS "hil" TIMEOUT 180 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
endif()
