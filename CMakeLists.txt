cmake_minimum_required(VERSION 3.25)
project(handclasp VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the benchmarks and the Ceres solves are meaningless in -O0.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

option(HANDCLASP_BUILD_TESTS "Build the tests" ON)
option(HANDCLASP_BUILD_SERVICE "Build the gRPC service (proto, db, server, client library)" ON)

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
