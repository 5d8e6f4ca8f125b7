# One folder per area, mirroring the source tree; each owns its CMakeLists.txt.
add_subdirectory(bank)
add_subdirectory(mesh)
add_subdirectory(fem)
add_subdirectory(scene)
add_subdirectory(builder)
