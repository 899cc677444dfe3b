# End-to-end tests of the CLI's spool (--spool DIR): the real handclaspd,
# stopped and restarted on the same port and database, and the real CLI.
if(TARGET handclaspd AND TARGET handclasp AND TARGET handclasp_client)
  add_executable(spool_e2e_test spool_e2e_test.cc server_process.cc)
  target_include_directories(spool_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(spool_e2e_test PRIVATE handclasp_client handclasp_proto gRPC::grpc++
                        nlohmann_json::nlohmann_json GTest::gtest_main Threads::Threads)
  target_compile_definitions(spool_e2e_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>"
    HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>"
    HANDCLASP_EXAMPLE_CSV="${PROJECT_SOURCE_DIR}/deploy/examples/floor_wall_12.csv")
  add_dependencies(spool_e2e_test handclaspd handclasp)
  handclasp_warnings(spool_e2e_test)
  gtest_discover_tests(spool_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 180)
endif()
