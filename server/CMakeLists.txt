# The gRPC service: a library with the handlers (for tests) and the
# `handclaspd` program.
find_package(OpenSSL REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)  # Debian's prometheus-cpp-dev

add_library(handclasp_server
  auth.cc
  call_gate.cc
  token_limits.cc
  sha256.cc
  compare.cc
  status_map.cc
  convert.cc
  validate.cc
  request_identity.cc
  solve.cc
  solve_pool.cc
  handler.cc
  service.cc
  cells_service.cc
  sessions_service.cc
  points_service.cc
  calibrations_service.cc
  watch_service.cc
  audit_service.cc
  parse_error_interceptor.cc
  log_format.cc
  metrics.cc
  metered_store.cc
  backup.cc
  migrate_command.cc
  failpoints.cc
  store_open.cc
  store_health.cc
)
target_include_directories(handclasp_server PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handclasp_server
  PUBLIC handclasp_proto handclasp_core handclasp_db gRPC::grpc++
  PRIVATE spdlog::spdlog nlohmann_json::nlohmann_json OpenSSL::Crypto CLI11::CLI11
          prometheus-cpp::core prometheus-cpp::pull)
handclasp_warnings(handclasp_server)

# What only the program needs: the config file and its reload (CLI11), and
# the systemd notify protocol (Debian's libsystemd-dev). Its own library so
# that tests link it.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
add_library(handclasp_daemon config.cc systemd.cc)
target_link_libraries(handclasp_daemon
  PUBLIC handclasp_server CLI11::CLI11
  PRIVATE spdlog::spdlog PkgConfig::SYSTEMD)
handclasp_warnings(handclasp_daemon)

# Test-only failpoints (HANDCLASP_FAILPOINT_SOLVE_DELAY_MS, see README.md):
# on for the builds the tests run against; a package build may turn them off,
# and the e2e tests that need them then skip.
option(HANDCLASP_TEST_FAILPOINTS "handclaspd honours the test-only HANDCLASP_FAILPOINT_* variables" ON)

add_executable(handclaspd main.cc)
if(HANDCLASP_TEST_FAILPOINTS)
  target_compile_definitions(handclaspd PRIVATE HANDCLASP_TEST_FAILPOINTS=1)
endif()
target_link_libraries(handclaspd PRIVATE handclasp_server handclasp_daemon
                      gRPC::grpc++_reflection spdlog::spdlog CLI11::CLI11 Threads::Threads
                      absl::synchronization)
handclasp_warnings(handclaspd)
install(TARGETS handclaspd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT server)
