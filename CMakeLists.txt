cmake_minimum_required(VERSION 3.25)
project(handclasp VERSION 0.1.0 LANGUAGES CXX)

option(HANDCLASP_FUZZ
  "Instrument for libFuzzer with ASan and UBSan (clang only) and build tests/fuzz as fuzzers" OFF)
set(HANDCLASP_SANITIZE "" CACHE STRING
  "Instrument every project target with a sanitizer: \"thread\" (ThreadSanitizer; deploy/tsan.sh) or empty")
set_property(CACHE HANDCLASP_SANITIZE PROPERTY STRINGS "" thread)

# Release by default: the benchmarks and the Ceres solves are meaningless in -O0.
# A fuzz build keeps assertions (Eigen's included): a failed one is a finding.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  if(HANDCLASP_FUZZ)
    set(CMAKE_BUILD_TYPE Debug CACHE STRING "Build type" FORCE)
  else()
    set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
  endif()
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
include(GNUInstallDirs)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

option(HANDCLASP_BUILD_TESTS "Build the tests" ON)
option(HANDCLASP_BUILD_SERVICE "Build the gRPC service (proto, db, server, client library)" ON)

# Everything compiled here is project code (third-party libraries are the
# prebuilt, uninstrumented Debian packages), so the sanitizer flags go on every
# target. They come after the build type's flags, so -O1 (fast enough to fuzz,
# still debuggable) and -gline-tables-only win over Debug's -g: line tables are
# all that sanitizer stack traces need, and full -g made the cold build, which
# CI pays for, take 6 min instead of 4. UBSan findings abort (no recovery) so
# that libFuzzer stops on them.
if(HANDCLASP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "HANDCLASP_FUZZ needs clang: configure with CC=clang-14 CXX=clang++-14")
  endif()
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all
                      -fsanitize=fuzzer-no-link -fno-omit-frame-pointer -O1 -gline-tables-only)
  add_link_options(-fsanitize=address,undefined)
endif()

# ThreadSanitizer (deploy/tsan.sh, README "ThreadSanitizer"): as above, only
# project code is instrumented; the Debian gRPC, protobuf, abseil and Ceres are
# not, which deploy/tsan.supp accounts for. -O1 and line tables only, as for
# the fuzzers: enough for TSan's stacks, and the cold build stays short.
if(HANDCLASP_SANITIZE STREQUAL "thread")
  if(HANDCLASP_FUZZ)
    message(FATAL_ERROR "HANDCLASP_SANITIZE=thread and HANDCLASP_FUZZ (ASan) cannot be combined")
  endif()
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "HANDCLASP_SANITIZE=thread needs clang (its ignore list): configure with CC=clang-14 CXX=clang++-14")
  endif()
  # The gRPC, protobuf and abseil headers' inline code stays uninstrumented,
  # like their libraries (the file says why).
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -O1 -gline-tables-only
                      -fsanitize-blacklist=${PROJECT_SOURCE_DIR}/deploy/tsan.ignorelist)
  add_link_options(-fsanitize=thread)
elseif(NOT HANDCLASP_SANITIZE STREQUAL "")
  message(FATAL_ERROR "HANDCLASP_SANITIZE: unknown value '${HANDCLASP_SANITIZE}' (\"thread\" or empty)")
endif()

# Warnings apply to project targets only (added through this helper), never to
# third-party headers, which are included as SYSTEM by their imported targets.
function(handclasp_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow
                         -Wnon-virtual-dtor -Wno-unused-parameter)
endfunction()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

if(HANDCLASP_BUILD_SERVICE)
  find_package(Threads REQUIRED)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
  find_package(SQLite3 REQUIRED)
  # The PostgreSQL engine (db/postgres_*) and the tests that reach a
  # PostgreSQL database directly: Debian's libpqxx-dev 6.4 (pkg-config).
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET GLOBAL libpqxx libpq)
  find_package(spdlog CONFIG REQUIRED)
endif()

if(HANDCLASP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

add_subdirectory(core)
if(HANDCLASP_BUILD_SERVICE)
  add_subdirectory(proto)
  add_subdirectory(db)
  add_subdirectory(server)
endif()
add_subdirectory(client)
if(HANDCLASP_BUILD_TESTS)
  add_subdirectory(tests)
endif()
# The ThreadSanitizer canary (a deliberate race that TSan must report, so a
# run proves TSan is active): only in a TSan build.
if(HANDCLASP_BUILD_TESTS AND HANDCLASP_SANITIZE STREQUAL "thread")
  add_subdirectory(tests/tsan)
endif()

# Install rules, the CMake package `handclasp` and the Debian packages
# (`cpack` in the build folder): deploy/packaging/.
if(HANDCLASP_BUILD_SERVICE AND NOT HANDCLASP_FUZZ)
  include(deploy/packaging/install.cmake)
  include(deploy/packaging/cpack.cmake)
endif()
