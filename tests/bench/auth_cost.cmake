# What a call refused for its token costs handclaspd (15 MiB bodies with a
# wrong token against small valid calls and against decoded 15 MiB bodies):
# build/tests/e2e/auth_cost_bench. Its --check mode (100 refused calls, the
# CPU bound in the program's header) is a ctest test. Included from
# tests/e2e/CMakeLists.txt, which has the ServerProcess helper.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(auth_cost_bench ${PROJECT_SOURCE_DIR}/tests/bench/auth_cost_bench.cc
                 ${CMAKE_CURRENT_SOURCE_DIR}/server_process.cc)
  target_include_directories(auth_cost_bench PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(auth_cost_bench PRIVATE handclasp_client handclasp_proto gRPC::grpc++
                        Threads::Threads)
  target_compile_definitions(auth_cost_bench PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(auth_cost_bench handclaspd)
  handclasp_warnings(auth_cost_bench)
  add_test(NAME bench.auth_cost_check COMMAND auth_cost_bench --check)
  # RUN_SERIAL: 1.5 GB through loopback; CPU per call of the server process
  # itself, but the latencies printed would suffer from neighbours.
  set_tests_properties(bench.auth_cost_check PROPERTIES LABELS bench-check TIMEOUT 180
                       RUN_SERIAL TRUE)
endif()
