# cmake -DGENERATOR=make_fuzz_corpus -DCORPUS=tests/fuzz/corpus -DOUT=dir -P check_generated.cmake
# Fails when the committed generated seeds (gen-*.bin) are not exactly what
# the generator writes now: missing, different or left over.
file(REMOVE_RECURSE ${OUT})
execute_process(COMMAND ${GENERATOR} ${OUT} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${GENERATOR} failed (${rc})")
endif()
file(GLOB_RECURSE generated RELATIVE ${OUT} ${OUT}/*/gen-*)
file(GLOB_RECURSE committed RELATIVE ${CORPUS} ${CORPUS}/*/gen-*)
set(stale ${committed})
foreach(f ${generated})
  list(REMOVE_ITEM stale ${f})
  execute_process(COMMAND ${CMAKE_COMMAND} -E compare_files ${OUT}/${f} ${CORPUS}/${f}
                  RESULT_VARIABLE differs)
  if(NOT differs EQUAL 0)
    message(FATAL_ERROR "${CORPUS}/${f} is missing or differs from the generator's; "
                        "run make_fuzz_corpus ${CORPUS}")
  endif()
endforeach()
if(stale)
  message(FATAL_ERROR "not written by the generator any more (delete them): ${stale}")
endif()
list(LENGTH generated n)
message(STATUS "${n} generated seeds match")
