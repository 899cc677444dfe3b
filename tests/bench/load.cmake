# The load benchmark: handclaspd under 32 concurrent clients (cell PCs and
# engineers) for minutes: build/tests/e2e/load_bench. Its --check mode (5 s,
# the README's read ratio) is a ctest test. Included from
# tests/e2e/CMakeLists.txt, which has the ServerProcess helper the benchmark
# starts the server with.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(load_bench ${PROJECT_SOURCE_DIR}/tests/bench/load_bench.cc
                 ${CMAKE_CURRENT_SOURCE_DIR}/server_process.cc)
  target_include_directories(load_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(load_bench PRIVATE handclasp_client handclasp_core handclasp_proto
                        gRPC::grpc++ Threads::Threads)
  target_compile_definitions(load_bench PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(load_bench handclaspd)
  handclasp_warnings(load_bench)
  # RUN_SERIAL: ratios of latencies within one run; a test beside it (the
  # other engine's load check, a crash test) would add its own load to one
  # method's calls and not to another's (in CI the two checks side by side
  # once gave CompareCalibrations 7.2x the Check).
  add_test(NAME bench.load_check COMMAND load_bench --check)
  set_tests_properties(bench.load_check PROPERTIES LABELS bench-check TIMEOUT 60 RUN_SERIAL TRUE)
  # The same mixed workload on PostgreSQL (deploy/test.sh's test cluster).
  add_test(NAME bench.load_check.pg COMMAND load_bench --check)
  set_tests_properties(bench.load_check.pg PROPERTIES LABELS bench-check TIMEOUT 60 RUN_SERIAL TRUE
                       ENVIRONMENT "HANDCLASP_TEST_ENGINE=postgres")
endif()
# How durable writes scale with clients (group commit): 1-64 writers against
# the RPC ceiling and the bare fsync rate: build/tests/e2e/write_scaling_bench.
# Its --check mode (32 writers over 1 writer, about 15 s) is a ctest test.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(write_scaling_bench ${PROJECT_SOURCE_DIR}/tests/bench/write_scaling_bench.cc
                 ${CMAKE_CURRENT_SOURCE_DIR}/server_process.cc)
  target_include_directories(write_scaling_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(write_scaling_bench PRIVATE handclasp_client handclasp_proto gRPC::grpc++
                        Threads::Threads)
  target_compile_definitions(write_scaling_bench PRIVATE
                             HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(write_scaling_bench handclaspd)
  handclasp_warnings(write_scaling_bench)
  add_test(NAME bench.write_scaling_check COMMAND write_scaling_bench --check)
  # RUN_SERIAL: a throughput ratio within one run, which other tests beside
  # it would skew.
  set_tests_properties(bench.write_scaling_check PROPERTIES LABELS bench-check TIMEOUT 120
                       RUN_SERIAL TRUE)
  # A preload library that makes every fsync slower (a disk whose flush costs
  # milliseconds), for measuring the benchmark where fsync dominates; README,
  # "Write scaling". Linked into nothing.
  add_library(slow_fsync MODULE ${PROJECT_SOURCE_DIR}/tests/bench/slow_fsync.cc)
  target_link_libraries(slow_fsync PRIVATE ${CMAKE_DL_LIBS})
  handclasp_warnings(slow_fsync)
endif()
