# Hostile input through the real server (NaN, huge and garbage messages,
# path-like and non-UTF-8 ids, 1 MB strings, a million points, concurrent
# activations): the real handclaspd, the client library and grpc::GenericStub
# for raw bytes. One program of several files (hostile_fixture.h lists them).
# Included from CMakeLists.txt here.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(hostile_e2e_test
    hostile_fixture.cc
    hostile_values_e2e_test.cc
    hostile_wire_e2e_test.cc
    hostile_strings_e2e_test.cc
    hostile_names_e2e_test.cc
    hostile_limits_e2e_test.cc
    hostile_concurrency_e2e_test.cc
    server_process.cc)
  target_include_directories(hostile_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(hostile_e2e_test PRIVATE handclasp_client handclasp_core handclasp_proto
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(hostile_e2e_test PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(hostile_e2e_test handclaspd)
  handclasp_warnings(hostile_e2e_test)
  gtest_discover_tests(hostile_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
  gtest_discover_tests(hostile_e2e_test TEST_PREFIX "pg." DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 120 ENVIRONMENT "HANDCLASP_TEST_ENGINE=postgres")
endif()
