# handclaspd's --config file, SIGHUP reload and systemd notify protocol
# (server/config.h, server/systemd.h), through the real server.
if(TARGET handclaspd AND TARGET handclasp_client)
  add_executable(config_e2e_test config_e2e_test.cc server_process.cc)
  target_include_directories(config_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(config_e2e_test PRIVATE handclasp_client handclasp_proto
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(config_e2e_test PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
  add_dependencies(config_e2e_test handclaspd)
  handclasp_warnings(config_e2e_test)
  gtest_discover_tests(config_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
