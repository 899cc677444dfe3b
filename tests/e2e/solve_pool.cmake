# End-to-end tests of the server's bounds on solves (issue 12): the bounded
# solve pool, deadlines and cancellation reaching the solve, SIGTERM during a
# solve (solve_pool_e2e_test, about 25 s), and a 100,000-point session solved
# through the server (solve_scale_e2e_test, label `solve-scale`: its time
# depends on the core, see server/README.md). Included from CMakeLists.txt here.
if(TARGET handclaspd AND TARGET handclasp_client)
  foreach(name solve_pool_e2e_test solve_scale_e2e_test)
    add_executable(${name} ${name}.cc server_process.cc)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE handclasp_client handclasp_core handclasp_proto
                          GTest::gtest_main Threads::Threads)
    target_compile_definitions(${name} PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
    if(HANDCLASP_TEST_FAILPOINTS)
      target_compile_definitions(${name} PRIVATE HANDCLASP_TEST_FAILPOINTS=1)
    endif()
    add_dependencies(${name} handclaspd)
    handclasp_warnings(${name})
  endforeach()
  # RUN_SERIAL: one case compares AddPoints latencies under load with idle
  # ones, which another test running beside it would blur.
  gtest_discover_tests(solve_pool_e2e_test
                       DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)
  gtest_discover_tests(solve_scale_e2e_test
                       DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 1800 LABELS solve-scale)
endif()
