# Monte-Carlo simulation of handclasp calibrations (handclasp_sim) and the
# statistical accuracy and quality tests built on it (experiments.h: the
# robust, coverage, tilt-prior and advice experiments shared with the
# benchmark). Fixed seeds; each test binary < 60 s in Release.
add_library(handclasp_sim simulation.cc simulation.h experiments.cc experiments.h
  tool_simulation.cc tool_simulation.h)
target_link_libraries(handclasp_sim PUBLIC handclasp_core)
handclasp_warnings(handclasp_sim)

add_executable(sim_simulation_test simulation_test.cc)
target_link_libraries(sim_simulation_test PRIVATE handclasp_sim GTest::gtest_main)
handclasp_warnings(sim_simulation_test)
gtest_discover_tests(sim_simulation_test TEST_PREFIX "sim." PROPERTIES TIMEOUT 60)

add_executable(sim_accuracy_test accuracy_test.cc)
target_link_libraries(sim_accuracy_test PRIVATE handclasp_sim GTest::gtest_main)
handclasp_warnings(sim_accuracy_test)
gtest_discover_tests(sim_accuracy_test TEST_PREFIX "sim." PROPERTIES TIMEOUT 60)

add_executable(sim_quality_test quality_test.cc)
target_link_libraries(sim_quality_test PRIVATE handclasp_sim GTest::gtest_main)
handclasp_warnings(sim_quality_test)
gtest_discover_tests(sim_quality_test TEST_PREFIX "sim." PROPERTIES TIMEOUT 120)

add_executable(sim_tool_fit_test tool_fit_test.cc)
target_link_libraries(sim_tool_fit_test PRIVATE handclasp_sim GTest::gtest_main)
handclasp_warnings(sim_tool_fit_test)
gtest_discover_tests(sim_tool_fit_test TEST_PREFIX "sim." DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
