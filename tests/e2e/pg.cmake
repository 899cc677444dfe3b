# PostgreSQL end-to-end tests: the real handclaspd on the throw-away test
# cluster (deploy/pg-cluster.sh; deploy/test.sh starts it): network faults on
# the database link through a fault-injecting proxy (pg_fault_e2e_test).
# The workflow, crash and hostile suites run on PostgreSQL too, as the "pg."
# copies registered beside them.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(pg_fault_e2e_test pg_fault_e2e_test.cc server_process.cc)
  target_include_directories(pg_fault_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(pg_fault_e2e_test PRIVATE handclasp_client handclasp_core handclasp_proto
                        SQLite::SQLite3 GTest::gtest_main Threads::Threads)
  target_compile_definitions(pg_fault_e2e_test PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(pg_fault_e2e_test handclaspd)
  handclasp_warnings(pg_fault_e2e_test)
  gtest_discover_tests(pg_fault_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
