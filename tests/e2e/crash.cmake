# Reliability end-to-end tests: the real handclaspd killed with SIGKILL under
# load and restarted on the same file and port (crash_e2e_test), and on a full
# or read-only store (disk_e2e_test: tmpfs mounts, as root or in a user
# namespace of its own; only the immutable-flag case needs the real root). Both open the database file with the SQLite C
# API afterwards for PRAGMA integrity_check.
if(TARGET handclaspd AND TARGET handclasp_client)
  find_package(OpenSSL REQUIRED)  # the point-set SHA-256 the test recomputes
  foreach(name crash_e2e_test disk_e2e_test)
    add_executable(${name} ${name}.cc server_process.cc)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE handclasp_client handclasp_core handclasp_proto
                          SQLite::SQLite3 OpenSSL::Crypto nlohmann_json::nlohmann_json
                          Threads::Threads)
    # disk_e2e_test has its own main (a user namespace when not root).
    if(name STREQUAL disk_e2e_test)
      target_link_libraries(${name} PRIVATE GTest::gtest)
    else()
      target_link_libraries(${name} PRIVATE GTest::gtest_main)
    endif()
    target_compile_definitions(${name} PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
    if(HANDCLASP_TEST_FAILPOINTS)
      target_compile_definitions(${name} PRIVATE HANDCLASP_TEST_FAILPOINTS=1)
    endif()
    add_dependencies(${name} handclaspd)
    handclasp_warnings(${name})
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 150)
  endforeach()
  # The crash test on PostgreSQL as well (SIGKILL of handclaspd under load;
  # the database server stays up). The disk tests are SQLite's own.
  # RUN_SERIAL: it restarts the shared test cluster (pg_ctl restart -m
  # immediate), which every other PostgreSQL test would feel.
  gtest_discover_tests(crash_e2e_test TEST_PREFIX "pg." DISCOVERY_TIMEOUT 60
                       PROPERTIES TIMEOUT 150 RUN_SERIAL TRUE
                                  ENVIRONMENT "HANDCLASP_TEST_ENGINE=postgres")
endif()
