# Unit and property tests of core/, one foo_test.cc per core/foo.cc.
foreach(name rotation conventions model validation estimator metrics resource_names
             linear_checks stop outlier_report large_sets tool_fit)
  add_executable(core_${name}_test ${name}_test.cc)
  target_link_libraries(core_${name}_test PRIVATE handclasp_core GTest::gtest_main)
  handclasp_warnings(core_${name}_test)
  gtest_discover_tests(core_${name}_test DISCOVERY_TIMEOUT 60)
endforeach()
target_compile_definitions(core_metrics_test PRIVATE
  HANDCLASP_PAPER_TABLE1="${PROJECT_SOURCE_DIR}/tests/data/paper_table1.csv")
