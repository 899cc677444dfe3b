# The `handclasp` command-line program. The commands live in a library so
# that tests and later front ends can link them.
add_library(handclasp_cli_lib STATIC
  advise_command.cc
  commands.cc
  offline_solve.cc
  pose_input.cc
  report_html.cc
  report_all_html.cc
  robot_formats.cc
  solution_json.cc
  solve_command.cc
)
target_include_directories(handclasp_cli_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handclasp_cli_lib PUBLIC
  handclasp_core handclasp_io CLI11::CLI11 nlohmann_json::nlohmann_json)
handclasp_warnings(handclasp_cli_lib)
# The service commands (cell, session, point, history, ...; service_commands.h).
if(TARGET handclasp_client)
  target_sources(handclasp_cli_lib PRIVATE service_commands.cc service_status.cc service_json.cc cell_commands.cc
    session_commands.cc point_commands.cc calibration_commands.cc watch_command.cc spool.cc
    spool_commands.cc spool_fs.cc audit_command.cc)
  target_link_libraries(handclasp_cli_lib PUBLIC handclasp_client)
else()
  target_sources(handclasp_cli_lib PRIVATE service_commands_stub.cc)
endif()
# The field-workflow commands (export, pose input, recalibrate; field_commands.h).
if(TARGET handclasp_client)
  target_sources(handclasp_cli_lib PRIVATE field_commands.cc export_command.cc pose_proto.cc
    recalibrate_command.cc bundle_commands.cc)
  find_package(OpenSSL REQUIRED)  # SHA-256 of a bundle's point set
  target_link_libraries(handclasp_cli_lib PUBLIC OpenSSL::Crypto)
  target_compile_definitions(handclasp_cli_lib PRIVATE HANDCLASP_VERSION="${PROJECT_VERSION}")
else()
  target_sources(handclasp_cli_lib PRIVATE field_commands_stub.cc bundle_commands_stub.cc)
endif()

# `report` (report_command.h; the HTML itself is report_html.cc, always built).
if(TARGET handclasp_client)
  target_sources(handclasp_cli_lib PRIVATE report_command.cc report_all.cc)
else()
  target_sources(handclasp_cli_lib PRIVATE report_command_stub.cc)
endif()

add_executable(handclasp main.cc)
target_link_libraries(handclasp PRIVATE handclasp_cli_lib)
handclasp_warnings(handclasp)
