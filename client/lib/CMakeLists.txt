# The C++ client library over the generated gRPC stub.
if(TARGET handclasp_proto)
  add_library(handclasp_client client.cc credentials.cc)
  target_include_directories(handclasp_client PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(handclasp_client PUBLIC handclasp_common handclasp_proto gRPC::grpc++)
  handclasp_warnings(handclasp_client)
endif()
