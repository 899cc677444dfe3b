# libFuzzer targets (README, "Fuzzing"), one LLVMFuzzerTestOneInput each.
# With HANDCLASP_FUZZ (clang) they link libFuzzer and deploy/fuzz.sh runs them;
# in the normal build each links replay_main.cc instead and CTest replays the
# seed corpus and every regression input, so what the fuzzer once found stays
# a test of the ordinary suite.
set(fuzz_dir ${CMAKE_CURRENT_SOURCE_DIR})
# A target's first regression folder adds a test: configure again when one appears.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${fuzz_dir}/regressions)

# handclasp_fuzz_target(NAME SOURCES src... LIBS lib...)
function(handclasp_fuzz_target)
  cmake_parse_arguments(arg "" "NAME" "SOURCES;LIBS" ${ARGN})
  if(HANDCLASP_FUZZ)
    set(exe ${arg_NAME})
    add_executable(${exe} ${arg_SOURCES})
    target_link_options(${exe} PRIVATE -fsanitize=fuzzer)
  else()
    set(exe ${arg_NAME}_replay)
    add_executable(${exe} ${arg_SOURCES} replay_main.cc)
    string(REGEX REPLACE "^fuzz_" "fuzz." test ${arg_NAME})
    add_test(NAME ${test}.corpus COMMAND ${exe} ${fuzz_dir}/corpus/${arg_NAME})
    set_tests_properties(${test}.corpus PROPERTIES TIMEOUT 300)
    # The folder exists once the fuzzer has found something in that target.
    if(EXISTS ${fuzz_dir}/regressions/${arg_NAME})
      add_test(NAME ${test}.regressions COMMAND ${exe} ${fuzz_dir}/regressions/${arg_NAME})
      set_tests_properties(${test}.regressions PROPERTIES TIMEOUT 300)
    endif()
  endif()
  target_link_libraries(${exe} PRIVATE ${arg_LIBS})
  handclasp_warnings(${exe})
endfunction()

# The CSV reader of client/io.
handclasp_fuzz_target(NAME fuzz_points_csv SOURCES fuzz_points_csv.cc LIBS handclasp_io)

if(TARGET handclasp_proto)
  # Controller poses: client/cli/pose_input.cc is compiled in directly rather
  # than linking handclasp_cli_lib, which would pull every CLI command and the
  # client library into the (cold, sanitized) fuzz build.
  handclasp_fuzz_target(NAME fuzz_pose
    SOURCES fuzz_pose.cc ${PROJECT_SOURCE_DIR}/client/cli/pose_input.cc
            ${PROJECT_SOURCE_DIR}/client/cli/pose_proto.cc
    LIBS handclasp_core handclasp_io handclasp_proto CLI11::CLI11)
endif()

if(TARGET handclasp_server)
  # Request validation through solving, on the real service and SQLite store.
  handclasp_fuzz_target(NAME fuzz_solve_request SOURCES fuzz_solve_request.cc
    LIBS handclasp_server handclasp_core handclasp_proto spdlog::spdlog)

  if(NOT HANDCLASP_FUZZ)
    # Writes the binary seeds (serialized requests, packed doubles). The test
    # fails when the committed seeds differ from what the generator writes.
    add_executable(make_fuzz_corpus make_fuzz_corpus.cc)
    target_include_directories(make_fuzz_corpus PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(make_fuzz_corpus PRIVATE handclasp_proto Eigen3::Eigen)
    handclasp_warnings(make_fuzz_corpus)
    add_test(NAME fuzz.corpus_is_generated
             COMMAND ${CMAKE_COMMAND} -DGENERATOR=$<TARGET_FILE:make_fuzz_corpus>
                     -DCORPUS=${fuzz_dir}/corpus -DOUT=${CMAKE_CURRENT_BINARY_DIR}/generated
                     -P ${fuzz_dir}/check_generated.cmake)
  endif()
endif()
