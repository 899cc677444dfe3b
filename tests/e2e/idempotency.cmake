# Exactly-once end-to-end tests: the real handclaspd behind a proxy that
# loses answers, the real client library and the real `handclasp`.
# Included from CMakeLists.txt here.
if(TARGET handclaspd AND TARGET handclasp AND TARGET handclasp_client)
  add_executable(idempotency_e2e_test idempotency_e2e_test.cc server_process.cc)
  target_include_directories(idempotency_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(idempotency_e2e_test PRIVATE handclasp_client handclasp_core
                        handclasp_proto gRPC::grpc++ SQLite::SQLite3 nlohmann_json::nlohmann_json
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(idempotency_e2e_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>"
    HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>")
  add_dependencies(idempotency_e2e_test handclaspd handclasp)
  handclasp_warnings(idempotency_e2e_test)
  gtest_discover_tests(idempotency_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
