# The bank loader (rt/bank). Seeds: tests/fuzz/corpus/bank, written by make_bank_corpus:
#   cmake --build <build> --target make_bank_corpus && <build>/tests/fuzz/make_bank_corpus tests/fuzz/corpus/bank
th_fuzz(fuzz_bank SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/bank.cc LIBS tensorhap::bank
        CORPUS ${CMAKE_CURRENT_SOURCE_DIR}/corpus/bank)

add_executable(make_bank_corpus ${CMAKE_CURRENT_SOURCE_DIR}/make_bank_corpus.cc)
target_link_libraries(make_bank_corpus PRIVATE tensorhap::bank $<BUILD_INTERFACE:tensorhap_warnings>)
