# Plant infrastructure end-to-end tests: the Prometheus endpoint and the JSON
# log (metrics_e2e_test), online backups and verify-store (backup_e2e_test),
# the robot-software exports, bundles and the plant report (plant_cli_e2e_test).
# All start the real handclaspd on loopback with a fresh database.
if(TARGET handclaspd AND TARGET handclasp_client)
  foreach(name metrics_e2e_test backup_e2e_test)
    add_executable(${name} ${name}.cc server_process.cc)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE handclasp_client handclasp_core handclasp_proto
                          SQLite::SQLite3 nlohmann_json::nlohmann_json GTest::gtest_main
                          Threads::Threads)
    target_compile_definitions(${name} PRIVATE HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>")
    add_dependencies(${name} handclaspd)
    handclasp_warnings(${name})
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
  endforeach()
endif()
if(TARGET handclaspd AND TARGET handclasp AND TARGET handclasp_client)
  add_executable(plant_cli_e2e_test plant_cli_e2e_test.cc server_process.cc)
  target_include_directories(plant_cli_e2e_test PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(plant_cli_e2e_test PRIVATE handclasp_core handclasp_proto gRPC::grpc++
                        nlohmann_json::nlohmann_json GTest::gtest_main Threads::Threads)
  target_compile_definitions(plant_cli_e2e_test PRIVATE
    HANDCLASPD_PATH="$<TARGET_FILE:handclaspd>"
    HANDCLASP_CLI_PATH="$<TARGET_FILE:handclasp>"
    HANDCLASP_EXAMPLE_CSV="${PROJECT_SOURCE_DIR}/deploy/examples/floor_wall_12.csv")
  add_dependencies(plant_cli_e2e_test handclaspd handclasp)
  handclasp_warnings(plant_cli_e2e_test)
  gtest_discover_tests(plant_cli_e2e_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120)
endif()
