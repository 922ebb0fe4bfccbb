# For building learner/eval and tests/repro before learner/CMakeLists.txt and tests/CMakeLists.txt
# include them (a build of one's own only):
#   cmake -S . -B build-repro -DCMAKE_PROJECT_INCLUDE=$PWD/tests/repro/local_build_hook.cmake
# Deferred to the end of the top-level directory, where add_subdirectory is not allowed: defines
# the same targets as learner/eval/CMakeLists.txt and tests/repro/CMakeLists.txt, unless the
# project already did.
cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL cmake_language EVAL CODE [[
  if(NOT TARGET cotrain_periodic_eval)
    add_library(cotrain_periodic_eval STATIC ${PROJECT_SOURCE_DIR}/learner/eval/periodic_evaluator.cc)
    target_link_libraries(cotrain_periodic_eval PUBLIC cotrain_learner cotrain_nn
                          PRIVATE cotrain_warnings)
  endif()
  if(NOT TARGET periodic_eval_test)
    cotrain_test(periodic_eval_test SOURCES ${PROJECT_SOURCE_DIR}/tests/repro/periodic_evaluator_test.cc
                 LIBS cotrain_periodic_eval)
    add_test(NAME repro_pipeline
             COMMAND /usr/bin/python3 -m unittest discover -s tests/repro -p "test_*.py" -v
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(repro_pipeline PROPERTIES
                         ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin;MPLBACKEND=Agg" TIMEOUT 240)
  endif()
]])
