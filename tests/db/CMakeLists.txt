# Store tests: real SQLite files in a temporary directory, no mocks.
add_executable(db_store_test
  migrations_test.cc
  store_test.cc
  store_history_test.cc
  durability_test.cc
  audit_test.cc
  request_log_test.cc
  group_commit_test.cc
  checkpoint_test.cc
)
target_link_libraries(db_store_test PRIVATE handclasp_db PkgConfig::PQXX GTest::gtest_main)
handclasp_warnings(db_store_test)
gtest_discover_tests(db_store_test TEST_PREFIX "db." DISCOVERY_TIMEOUT 60)

# Benchmark program (not a ctest test): 10,000 versions in one cell and a
# million calibrations in the file. Run: store_bench [--calibrations N] [DIR]
add_executable(store_bench store_bench.cc)
target_link_libraries(store_bench PRIVATE handclasp_db)
handclasp_warnings(store_bench)

# Power loss simulated at the SQLite level (a VFS that keeps only what was
# synced): its own executable, since the VFS becomes the process's default.
add_executable(db_power_loss_test
  power_loss_vfs.cc
  power_loss_test.cc
)
target_link_libraries(db_power_loss_test PRIVATE handclasp_db GTest::gtest_main)
handclasp_warnings(db_power_loss_test)
gtest_discover_tests(db_power_loss_test TEST_PREFIX "db." DISCOVERY_TIMEOUT 60)

# The PostgreSQL engine's own tests (the contract runs in db_store_test):
# against the throw-away cluster of deploy/pg-cluster.sh; they skip without
# HANDCLASP_TEST_PG_URI.
add_executable(db_postgres_test postgres_store_test.cc)
target_link_libraries(db_postgres_test PRIVATE handclasp_db PkgConfig::PQXX GTest::gtest_main)
handclasp_warnings(db_postgres_test)
gtest_discover_tests(db_postgres_test TEST_PREFIX "db." DISCOVERY_TIMEOUT 60)
