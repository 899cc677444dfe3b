# The accuracy benchmark: every estimator on every simulated scenario, as one
# table. A program, not a ctest test: run build/tests/bench/accuracy_bench.
add_executable(accuracy_bench accuracy_bench.cc)
target_link_libraries(accuracy_bench PRIVATE handclasp_sim CLI11::CLI11)
handclasp_warnings(accuracy_bench)
