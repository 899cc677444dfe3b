# End-to-end tests: the real handclaspd binary, driven by the client library.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(e2e_test e2e_test.cc server_process.cc)
  target_include_directories(e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(e2e_test PRIVATE handclasp_client handclasp_core handclasp_proto
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(e2e_test PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(e2e_test handclaspd)
  handclasp_warnings(e2e_test)
  gtest_discover_tests(e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
  # The same workflow on PostgreSQL (server_process.h, TestEngineIsPostgres).
  gtest_discover_tests(e2e_test TEST_PREFIX "pg." DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 120 ENVIRONMENT "HANDCLASP_TEST_ENGINE=postgres")
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/cli.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/field.cmake)

# Transport security and tokens (certificates made with the openssl CLI at
# test time).
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(security_e2e_test security_e2e_test.cc server_process.cc)
  target_include_directories(security_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(security_e2e_test PRIVATE handclasp_client handclasp_core handclasp_proto
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(security_e2e_test PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(security_e2e_test handclaspd)
  if(TARGET handclasp)
    target_compile_definitions(security_e2e_test PRIVATE
                               HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>")
    add_dependencies(security_e2e_test handclasp)
  endif()
  handclasp_warnings(security_e2e_test)
  gtest_discover_tests(security_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/spool.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/crash.cmake)
include(${PROJECT_SOURCE_DIR}/tests/bench/load.cmake)
include(${PROJECT_SOURCE_DIR}/tests/bench/auth_cost.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/hostile.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/plant.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/config.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/idempotency.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/solve_pool.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/pg.cmake)

# Several server addresses: round robin, failover and watch resume across two
# real handclaspd on separate SQLite files, through the library and the CLI.
if(TARGET handclaspd AND TARGET handclasp AND TARGET handclasp_client)
  add_executable(multi_server_e2e_test multi_server_e2e_test.cc server_process.cc)
  target_include_directories(multi_server_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(multi_server_e2e_test PRIVATE handclasp_client handclasp_core
                        handclasp_proto gRPC::grpc++ nlohmann_json::nlohmann_json
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(multi_server_e2e_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>"
    HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>")
  add_dependencies(multi_server_e2e_test handclaspd handclasp)
  handclasp_warnings(multi_server_e2e_test)
  gtest_discover_tests(multi_server_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/migrate.cmake)
