# The C++ client library over the generated gRPC stub. Installed (component
# client) as handclasp::client of the CMake package `handclasp`
# (deploy/packaging/install.cmake).
if(TARGET handclasp_proto)
  add_library(handclasp_client client.cc credentials.cc)
  target_include_directories(handclasp_client PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
  target_link_libraries(handclasp_client PUBLIC handclasp_common handclasp_proto gRPC::grpc++)
  set_target_properties(handclasp_client PROPERTIES EXPORT_NAME client)
  handclasp_warnings(handclasp_client)
  install(TARGETS handclasp_client
          EXPORT handclaspTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT client
          INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/handclasp)
  install(FILES client.h credentials.h server_list.h
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/handclasp/client/lib COMPONENT client)
endif()
