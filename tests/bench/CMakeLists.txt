# benchmarks
# tensorhap-bench-build: the build benchmark (ours vs an Eigen SimplicialLDLT one-right-hand-side baseline, same run).
# scripts/bench runs it in full on liver_fine; ctest only proves that it works, on the small liver.
add_executable(tensorhap-bench-build build_bench.cc)
target_link_libraries(tensorhap-bench-build PRIVATE tensorhap::builder Eigen3::Eigen
                      $<BUILD_INTERFACE:tensorhap_warnings>)
target_compile_definitions(tensorhap-bench-build PRIVATE TENSORHAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_test(NAME bench_build_smoke
         COMMAND tensorhap-bench-build --scene ${PROJECT_SOURCE_DIR}/config/scenes/liver.toml --repeat 1
                 --baseline-fraction 1 --csv ${CMAKE_CURRENT_BINARY_DIR}/smoke/build_bench.csv
                 --json ${CMAKE_CURRENT_BINARY_DIR}/smoke/build_bench.json)
# Fails on a wrong exit status only (a failed cross-check or an error); timings are never asserted.
set_tests_properties(bench_build_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 120)
