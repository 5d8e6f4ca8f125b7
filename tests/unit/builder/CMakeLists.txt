# Every <unit>_test.cc here is its own test binary builder_<unit>_test, labelled "unit".
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(builder_${n} SOURCES ${t} LIBS tensorhap::builder)
endforeach()
# cli_test runs the tool as a process.
add_dependencies(builder_cli_test tensorhap-build)
# Real-size meshes (gmsh beams up to 44k tets, the 5569-node liver): still run by scripts/test, but left out of
# the sanitizer pass, where they would take minutes.
set_tests_properties(builder_convergence_test builder_pruning_liver_test PROPERTIES LABELS "unit;slow")
