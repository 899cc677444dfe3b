# `handclaspd migrate-store` (migrate_store_e2e_test): a real server's SQLite
# history copied into a fresh database of the PostgreSQL test cluster and
# served from there. Reaches the target directly with libpqxx (its row
# counts); skips without the cluster (tests/db/pg_test_db.h).
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(migrate_store_e2e_test migrate_store_e2e_test.cc server_process.cc)
  target_include_directories(migrate_store_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(migrate_store_e2e_test PRIVATE handclasp_client handclasp_core
                        handclasp_proto SQLite::SQLite3 PkgConfig::PQXX GTest::gtest_main
                        Threads::Threads)
  target_compile_definitions(migrate_store_e2e_test PRIVATE
                             HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(migrate_store_e2e_test handclaspd)
  handclasp_warnings(migrate_store_e2e_test)
  gtest_discover_tests(migrate_store_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endif()
