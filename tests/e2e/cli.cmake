# CLI end-to-end tests (the real handclaspd driven by the real `handclasp`)
# and the service latency benchmark. Included from CMakeLists.txt here.
if(TARGET handclaspd AND TARGET handclasp AND TARGET handclasp_client)
  add_executable(cli_e2e_test cli_e2e_test.cc server_process.cc)
  target_include_directories(cli_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(cli_e2e_test PRIVATE handclasp_proto gRPC::grpc++ nlohmann_json::nlohmann_json
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(cli_e2e_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>"
    HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>"
    HANDCLASP_EXAMPLE_CSV="${PROJECT_SOURCE_DIR}/deploy/examples/floor_wall_12.csv")
  add_dependencies(cli_e2e_test handclaspd handclasp)
  handclasp_warnings(cli_e2e_test)
  gtest_discover_tests(cli_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 180)

  # p50/p99 latencies of the service's calls; its --check mode (the README's
  # ratios, about 3 s) is a ctest test.
  add_executable(service_bench ../bench/service_bench.cc server_process.cc)
  target_include_directories(service_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(service_bench PRIVATE handclasp_client handclasp_proto gRPC::grpc++
                        SQLite::SQLite3 Threads::Threads)
  target_compile_definitions(service_bench PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(service_bench handclaspd)
  handclasp_warnings(service_bench)
  add_test(NAME bench.service_check COMMAND service_bench --check)
  set_tests_properties(bench.service_check PROPERTIES LABELS bench-check TIMEOUT 60)
endif()
