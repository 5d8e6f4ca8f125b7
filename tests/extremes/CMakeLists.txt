# Numerical stability at the extremes (issue 6, docs/extremes.md): one binary per theme, labelled "extremes".
# `ctest -L extremes -V` prints every table docs/extremes.md quotes. Fast ones are also "unit" (they run under the
# sanitizers); those above 10 s are "slow" instead, which the sanitizer pass (-L unit -LE slow) leaves out.
function(th_extremes name labels)
  th_test(extremes_${name}_test SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/${name}_test.cc LIBS ${ARGN} LABELS "${labels}")
endfunction()

th_extremes(poisson "extremes;unit" tensorhap::builder)
th_extremes(contrast "extremes;unit" tensorhap::builder)
th_extremes(springs "extremes;unit" tensorhap::builder)
th_extremes(slivers "extremes;unit" tensorhap::builder)
th_extremes(float32 "extremes;unit" tensorhap::builder)
th_extremes(displacement "extremes;unit" tensorhap::rt_contact tensorhap::builder)
th_extremes(contact_nodes "extremes;unit" tensorhap::rt_contact tensorhap::builder)
# contact_nodes checks rt/contact's private inverse directly, as tests/unit/contact/inverse_test does.
target_include_directories(extremes_contact_nodes_test PRIVATE ${PROJECT_SOURCE_DIR}/rt/contact/src)
th_extremes(mesh_size "extremes;slow" tensorhap::builder)
