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

# tensorhap-bench-tick: per-tick compute (contact + force + safety, and the whole Controller::step) on liver_fine
# with ~1/4/16 probe points and a fixed retractor, and PeriodicLoop wake-up jitter next to cyclictest in the same run.
# scripts/bench-tick runs it in full; ctest only proves that it works (a few hundred ticks, 0.2 s of jitter, no
# cyclictest).
add_executable(tensorhap-bench-tick tick_bench.cc)
target_link_libraries(tensorhap-bench-tick PRIVATE tensorhap::builder tensorhap::rt_controller tensorhap::rt_loop
                      tensorhap::rig_sim Eigen3::Eigen Threads::Threads $<BUILD_INTERFACE:tensorhap_warnings>)
target_compile_definitions(tensorhap-bench-tick PRIVATE TENSORHAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_test(NAME bench_tick_smoke
         COMMAND tensorhap-bench-tick --ticks 200 --warmup 20 --search-ticks 20 --jitter-seconds 0.2 --rates 1000
                 --no-cyclictest --csv ${CMAKE_CURRENT_BINARY_DIR}/smoke/tick_bench.csv
                 --json ${CMAKE_CURRENT_BINARY_DIR}/smoke/tick_bench.json)
# Fails on a wrong exit status only (an error); timings are never asserted.
set_tests_properties(bench_tick_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 60)

# tensorhap-bench latency (tests/bench/latency.py, run through scripts/tensorhap-bench): tensorhapd on the sim rig
# and the demo scene at 1 and 4 kHz, idle and under stress-ng, next to cyclictest. ctest only proves that it runs
# and writes consistent outputs (1 s per run). RUN_SERIAL: its stress-ng load must not slow the other tests.
add_test(NAME bench_latency_smoke
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/latency_smoke.sh ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/smoke/latency)
set_tests_properties(bench_latency_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 120 RUN_SERIAL TRUE)

# tensorhap-bench-tradeoff: the speed vs accuracy sweep on one scene (bank threshold x precision, contact law,
# contact-set cap, tool radius; error against threshold 0 / float64 / cap 64, per-tick time, bank size, build time,
# flat-punch and cantilever analytic checks). tests/bench/tradeoff.py drives it over the livers and gmsh meshes and
# plots. ctest only proves that the whole pipeline runs and writes well-formed CSV/JSON/PNG (--smoke: the small
# liver, a tiny grid, a 3-level gmsh block and cantilever); timings are never asserted.
add_executable(tensorhap-bench-tradeoff tradeoff_bench.cc)
target_link_libraries(tensorhap-bench-tradeoff PRIVATE tensorhap::builder tensorhap::rt_controller Eigen3::Eigen
                      Threads::Threads $<BUILD_INTERFACE:tensorhap_warnings>)
target_compile_definitions(tensorhap-bench-tradeoff PRIVATE TENSORHAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_test(NAME bench_tradeoff_smoke
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/bench/tradeoff.py --smoke
                 --build-dir ${PROJECT_BINARY_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/smoke/tradeoff)
# Fails on a wrong exit status only: an error, or an output that is missing or malformed.
set_tests_properties(bench_tradeoff_smoke PROPERTIES LABELS "bench;smoke" TIMEOUT 30)
