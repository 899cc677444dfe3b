# The accuracy benchmark: every estimator on every simulated scenario, as one
# table: run build/tests/bench/accuracy_bench. Its --check mode (the README's
# headline figures at a reduced size, fixed seed) is a ctest test.
add_executable(accuracy_bench accuracy_bench.cc)
target_link_libraries(accuracy_bench PRIVATE handclasp_sim CLI11::CLI11)
handclasp_warnings(accuracy_bench)
# Label bench-check (ctest -L bench-check). COST: the longest test (about
# 50 s alone on 2 cores), so that ctest -j starts it first, next to the others.
add_test(NAME bench.accuracy_check COMMAND accuracy_bench --check)
set_tests_properties(bench.accuracy_check PROPERTIES LABELS bench-check TIMEOUT 300 COST 1000)

# The cost of a solve from 12 to 100,000 points (time, peak memory, growth
# exponent, stop latency) and the 12-point fit against Eigen::umeyama with
# Google Benchmark (libbenchmark-dev): run build/tests/bench/solve_scaling_bench.
# Its --check mode (a reduced set, the README's targets with margins) is a
# ctest test; about 30-60 s on the shared 2-core machine.
find_package(benchmark REQUIRED)
add_executable(solve_scaling_bench solve_scaling_bench.cc)
target_link_libraries(solve_scaling_bench PRIVATE handclasp_core benchmark::benchmark)
handclasp_warnings(solve_scaling_bench)
add_test(NAME bench.solve_scaling_check COMMAND solve_scaling_bench --check)
set_tests_properties(bench.solve_scaling_check PROPERTIES LABELS bench-check TIMEOUT 300 COST 500)

# The base frame estimated with the tool offsets against the nominal-offset fit,
# the Cramer-Rao bound and degenerate orientation sets: run
# build/tests/bench/tool_fit_bench. Its --check mode (the issue's targets at a
# reduced size) is a ctest test.
add_executable(tool_fit_bench tool_fit_bench.cc)
target_link_libraries(tool_fit_bench PRIVATE handclasp_sim)
handclasp_warnings(tool_fit_bench)
add_test(NAME bench.tool_fit_check COMMAND tool_fit_bench --check)
set_tests_properties(bench.tool_fit_check PROPERTIES LABELS bench-check TIMEOUT 600 COST 800)
