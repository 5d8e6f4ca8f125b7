# Scripted sessions on the simulated rig over the bundled livers (docs/contact.md, "Fidelity"): label "fidelity".
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(t IN LISTS tests)
  get_filename_component(n ${t} NAME_WE)
  th_test(fidelity_${n} SOURCES ${t} LIBS tensorhap::daemon_config tensorhap::builder LABELS fidelity)
  target_include_directories(fidelity_${n} PRIVATE ${PROJECT_SOURCE_DIR}/rt/contact/src)
endforeach()
