# Unit tests of the service's own pieces (SHA-256, comparison maths, tokens and
# roles, the stored point-set text and residuals JSON).
if(TARGET handclasp_server)
  add_executable(server_test sha256_test.cc compare_test.cc auth_test.cc stored_text_test.cc)
  target_link_libraries(server_test PRIVATE handclasp_server handclasp_core GTest::gtest_main)
  handclasp_warnings(server_test)
  gtest_discover_tests(server_test PROPERTIES TIMEOUT 60)
endif()

# handclaspd's config file and its reload (server/config.h).
if(TARGET handclasp_daemon)
  add_executable(config_test config_test.cc)
  target_link_libraries(config_test PRIVATE handclasp_daemon handclasp_server GTest::gtest_main)
  handclasp_warnings(config_test)
  gtest_discover_tests(config_test PROPERTIES TIMEOUT 60)
endif()
