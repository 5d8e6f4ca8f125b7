# The scene parser (offline/src/scene/scene.cc): TOML syntax, keys, types and ranges. Seeds: tests/fuzz/corpus/scene,
# the bundled scenes plus variants that use every key of the format.
th_fuzz(fuzz_scene SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/scene.cc LIBS tensorhap::scene
        CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/scene)
