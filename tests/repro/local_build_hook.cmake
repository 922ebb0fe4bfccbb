# For building tests/repro before tests/CMakeLists.txt includes it:
#   cmake -S . -B build-repro -DCMAKE_PROJECT_INCLUDE=$PWD/tests/repro/local_build_hook.cmake
# Adds tests/repro (and with it learner/eval) at the end of the top-level directory, unless the
# project already did.
cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL cmake_language EVAL CODE [[
  if(NOT TARGET periodic_eval_test)
    add_subdirectory(${PROJECT_SOURCE_DIR}/tests/repro ${CMAKE_BINARY_DIR}/tests/repro)
  endif()
]])
