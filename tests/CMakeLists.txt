# One folder per layer. Each is added when present so that work in progress on
# one layer never blocks the others from building.
foreach(dir core sim cli db server e2e bench)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
