# One folder per layer. Each is added when present so that work in progress on
# one layer never blocks the others from building.
set(test_dirs core sim cli bench fuzz)
if(HANDCLASP_BUILD_SERVICE)
  list(APPEND test_dirs db server e2e)
endif()
foreach(dir ${test_dirs})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
