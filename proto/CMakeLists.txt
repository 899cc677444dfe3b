# The API: every generated file (messages and gRPC stubs, handclasp and the
# standard health protocol) in ONE library, generated into the build tree so
# that `#include "handclasp/v1/handclasp.pb.h"` and
# `#include "handclasp/v1/handclasp.grpc.pb.h"` work for every dependent.
set(HANDCLASP_PROTOS
  ${CMAKE_CURRENT_SOURCE_DIR}/handclasp/v1/handclasp.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/health.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/google/rpc/status.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/google/rpc/error_details.proto
)

# error_info.cc: the one encoder/decoder of the error details (its header says why).
add_library(handclasp_proto ${HANDCLASP_PROTOS} error_info.cc)
set(HANDCLASP_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${HANDCLASP_PROTO_OUT})

protobuf_generate(TARGET handclasp_proto
  LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} ${Protobuf_INCLUDE_DIRS}
  PROTOC_OUT_DIR ${HANDCLASP_PROTO_OUT})
protobuf_generate(TARGET handclasp_proto
  LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=\$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} ${Protobuf_INCLUDE_DIRS}
  PROTOC_OUT_DIR ${HANDCLASP_PROTO_OUT})

# Generated code: SYSTEM so that project warning flags never apply to it.
target_include_directories(handclasp_proto SYSTEM PUBLIC $<BUILD_INTERFACE:${HANDCLASP_PROTO_OUT}>)
target_include_directories(handclasp_proto PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(handclasp_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
# Let dependents (the server, for reflection) find the .proto files.
set(HANDCLASP_PROTO_DIR ${CMAKE_CURRENT_SOURCE_DIR} PARENT_SCOPE)
