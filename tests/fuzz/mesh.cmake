# The mesh readers (offline/src/mesh/io_*.cc), one target per format. Seeds: tests/fuzz/corpus/mesh_<fmt>, small
# valid files (the tetgen seeds are .node, .ele and .face joined by NUL bytes).
foreach(fmt gmsh vtk vtu tetgen vega medit)
  th_fuzz(fuzz_mesh_${fmt} SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/mesh_${fmt}.cc LIBS tensorhap::mesh
          CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/mesh_${fmt})
endforeach()
