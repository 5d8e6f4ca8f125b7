# Image readers: NRRD and MetaImage headers plus attached data. base_dir does not exist, so detached data files
# fail cleanly with InputError.
th_fuzz(fuzz_image_nrrd SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/image_nrrd.cc LIBS tensorhap::fem
        CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/image_nrrd)
th_fuzz(fuzz_image_mhd SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/image_mhd.cc LIBS tensorhap::fem
        CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/image_mhd)
