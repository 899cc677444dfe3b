# Tests of the client's file formats and of the `handclasp` program.

# CSV reader, in process.
add_executable(cli_points_csv_test points_csv_test.cc)
target_link_libraries(cli_points_csv_test PRIVATE handclasp_io GTest::gtest_main)
handclasp_warnings(cli_points_csv_test)
gtest_discover_tests(cli_points_csv_test TEST_PREFIX "cli.")

# The real `handclasp` binary, run as a child process (the fixture:
# handclasp_cli_fixture.h).
add_executable(cli_handclasp_test handclasp_cli_solve_test.cc handclasp_cli_errors_test.cc
  handclasp_cli_estimators_test.cc handclasp_cli_advise_test.cc handclasp_cli_tools_test.cc)
target_include_directories(cli_handclasp_test PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(cli_handclasp_test PRIVATE
  Eigen3::Eigen nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(cli_handclasp_test PRIVATE
  HANDCLASP_BINARY="$<TARGET_FILE:handclasp>"
  HANDCLASP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_handclasp_test handclasp)
handclasp_warnings(cli_handclasp_test)
gtest_discover_tests(cli_handclasp_test TEST_PREFIX "cli.")

# One-off generator of deploy/examples/*.csv (see its header comment).
add_executable(make_example_points make_example_points.cc)
target_link_libraries(make_example_points PRIVATE Eigen3::Eigen)
handclasp_warnings(make_example_points)

# Controller-pose input of point add / import (client/cli/pose_input.h), in process.
if(TARGET handclasp_client)
  add_executable(cli_pose_input_test pose_input_test.cc)
  target_link_libraries(cli_pose_input_test PRIVATE handclasp_cli_lib GTest::gtest_main)
  handclasp_warnings(cli_pose_input_test)
  gtest_discover_tests(cli_pose_input_test TEST_PREFIX "cli.")
endif()

# The HTML report (client/cli/report_html.h), in process: no server.
add_executable(cli_report_html_test report_html_test.cc)
target_link_libraries(cli_report_html_test PRIVATE handclasp_cli_lib GTest::gtest_main)
handclasp_warnings(cli_report_html_test)
gtest_discover_tests(cli_report_html_test TEST_PREFIX "cli.")

# The robot-software export formats (client/cli/robot_formats.h), in process.
add_executable(cli_robot_formats_test robot_formats_test.cc)
target_link_libraries(cli_robot_formats_test PRIVATE handclasp_cli_lib GTest::gtest_main)
handclasp_warnings(cli_robot_formats_test)
gtest_discover_tests(cli_robot_formats_test TEST_PREFIX "cli.")

# The spool's decision table (client/cli/spool.h DecideSpooledEntry), in process.
if(TARGET handclasp_client)
  add_executable(cli_spool_decision_test spool_decision_test.cc)
  target_link_libraries(cli_spool_decision_test PRIVATE handclasp_cli_lib GTest::gtest_main)
  handclasp_warnings(cli_spool_decision_test)
  gtest_discover_tests(cli_spool_decision_test TEST_PREFIX "cli.")
endif()

# Power cuts during spool appends and flushes: the spool in process on a
# simulated disk (sim_spool_fs.h), against the real handclaspd.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(cli_spool_power_cut_test spool_power_cut_test.cc sim_spool_fs.cc
    ${PROJECT_SOURCE_DIR}/tests/e2e/server_process.cc)
  target_include_directories(cli_spool_power_cut_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(cli_spool_power_cut_test PRIVATE handclasp_cli_lib GTest::gtest_main
    Threads::Threads)
  target_compile_definitions(cli_spool_power_cut_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(cli_spool_power_cut_test handclaspd)
  handclasp_warnings(cli_spool_power_cut_test)
  gtest_discover_tests(cli_spool_power_cut_test TEST_PREFIX "cli." DISCOVERY_TIMEOUT 60
    PROPERTIES TIMEOUT 180)
endif()
