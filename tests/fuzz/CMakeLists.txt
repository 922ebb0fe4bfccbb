# Fuzz targets. In the normal build each target links replay_main.cc and replays the committed
# corpus and regression inputs as a CTest test; with -DCOTRAIN_FUZZ=ON (clang, scripts/fuzz.sh) the
# same sources link libFuzzer instead.
set(COTRAIN_FUZZ_TARGETS config fragment hello checkpoint)
set(fuzz_libs_config cotrain_config)
set(fuzz_libs_fragment cotrain_learner_service cotrain_wire)
set(fuzz_libs_hello cotrain_learner_service)
set(fuzz_libs_checkpoint cotrain_checkpoint_layout)  # no LibTorch: see fuzz_checkpoint.cc

foreach(t ${COTRAIN_FUZZ_TARGETS})
  if(COTRAIN_FUZZ)
    add_executable(fuzz_${t} fuzz_${t}.cc)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${t} fuzz_${t}.cc replay_main.cc)
    add_test(NAME fuzz_regressions_${t}
             COMMAND fuzz_${t} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t}
                     ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${t})
  endif()
  target_link_libraries(fuzz_${t} PRIVATE ${fuzz_libs_${t}} cotrain_warnings)
endforeach()

add_executable(fuzz_make_seeds make_seeds.cc)
target_link_libraries(fuzz_make_seeds PRIVATE cotrain_learner_service cotrain_wire)

# Every libFuzzer target briefly (COTRAIN_CI_FUZZ_SECONDS each, default 10) on what
# `scripts/fuzz.sh --build-only` built into build-fuzz/ (scripts/test.sh does, before ctest);
# skipped (77) where it was not built. One core: it runs beside the computing tests (no cpu lock).
if(NOT COTRAIN_FUZZ)
  add_test(NAME fuzz_brief
           COMMAND sh -c "exec scripts/fuzz.sh --no-build \"\${COTRAIN_CI_FUZZ_SECONDS:-10}\""
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(fuzz_brief PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
endif()
