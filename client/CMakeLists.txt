# io/  file formats (CSV of handclasp points) -- no network
# lib/ the C++ client library over the generated gRPC stub
# cli/ the `handclasp` command-line program
foreach(dir io lib cli)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# The CLI in the client package (deploy/packaging/install.cmake).
if(TARGET handclasp)
  install(TARGETS handclasp RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT client)
endif()
