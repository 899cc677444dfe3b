# End-to-end tests of the field-workflow commands (export, pose input,
# recalibrate): the real handclaspd driven by the real `handclasp`.
# Included from CMakeLists.txt here.
if(TARGET handclaspd AND TARGET handclasp AND TARGET handclasp_client)
  add_executable(field_e2e_test field_e2e_test.cc server_process.cc)
  target_include_directories(field_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(field_e2e_test PRIVATE handclasp_core handclasp_proto gRPC::grpc++
                        nlohmann_json::nlohmann_json
                        GTest::gtest_main Threads::Threads)
  target_compile_definitions(field_e2e_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>"
    HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>"
    HANDCLASP_EXAMPLE_CSV="${PROJECT_SOURCE_DIR}/deploy/examples/floor_wall_12.csv")
  add_dependencies(field_e2e_test handclaspd handclasp)
  handclasp_warnings(field_e2e_test)
  gtest_discover_tests(field_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 180)
endif()
