# One test target per folder of the code. Folders below add theirs with cotrain_test().
# scripts/test.sh runs ctest -j2, and every test that computes holds RESOURCE_LOCK cpu: they run
# one at a time, as on one core each, while tests that mostly wait (cluster_netns: link cuts and
# timeouts) and quick static checks run beside them. A new computing test takes the lock too.
# COMPUTE: the binary runs LibTorch; its main sets the compute threads as every main() does.
add_library(cotrain_test_compute_main STATIC testing/compute_main.cc)
target_link_libraries(cotrain_test_compute_main PUBLIC cotrain_nn GTest::gtest)
# HOST_PORTS: the binary connects Gloo ranks (learner/gloo_group.h). A Gloo pair takes the first
# connection that reaches its port, and scripts/container_test.sh polls loopback ports it has only
# reserved (the containers' metrics) until their servers listen: run beside it, a pair that had
# drawn such a port would be taken by a scrape. The host_ports lock keeps the two apart.
function(cotrain_test name)
  cmake_parse_arguments(T "COMPUTE;HOST_PORTS" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  if(T_COMPUTE)
    set(main cotrain_test_compute_main)
  else()
    set(main GTest::gtest_main)
  endif()
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gmock ${main}
                        cotrain_warnings)
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin"
                                  RESOURCE_LOCK cpu)
  if(T_HOST_PORTS)
    # Both locks; a list does not survive gtest_discover_tests' PROPERTIES, so a file that CTest
    # reads after the discovered tests sets them on ${name}_TESTS (the tests it found).
    set(locks_file ${CMAKE_CURRENT_BINARY_DIR}/${name}_locks.cmake)
    file(WRITE ${locks_file}
         "set_tests_properties(\${${name}_TESTS} PROPERTIES RESOURCE_LOCK \"cpu;host_ports\")\n")
    set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${locks_file})
  endif()
endfunction()

cotrain_test(config_test SOURCES config/config_test.cc LIBS cotrain_config)
cotrain_test(env_test SOURCES env/geometry_test.cc env/ekf_test.cc env/tracking_env_test.cc
             env/vector_env_test.cc LIBS cotrain_env)
cotrain_test(policy_test SOURCES policy/policy_test.cc LIBS cotrain_policy)
cotrain_test(tools_test COMPUTE SOURCES tools/trace_test.cc tools/cli_test.cc tools/exploit_test.cc
             LIBS cotrain_tools)
add_dependencies(tools_test cotrain)
target_precompile_headers(tools_test REUSE_FROM cotrain_nn)  # exploit_test includes LibTorch
# A run dir that fills up: a real tmpfs of a few hundred KiB (needs root; skipped, exit 77,
# where it cannot mount).
add_test(NAME disk_full COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_disk_full.py)
set_tests_properties(disk_full PROPERTIES ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin"
                     SKIP_RETURN_CODE 77 TIMEOUT 600 RESOURCE_LOCK cpu)

# Every script and binary answers --help before it does any work (nothing built or installed).
add_test(NAME help COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_help.py
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(help PROPERTIES ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin" TIMEOUT 300)

# The bad-input table (issue 35): every bad invocation of the three binaries and of the scripts
# gets its exit code and one line "PROGRAM: error: ...", no backtrace, nothing left behind,
# nothing started. No RESOURCE_LOCK cpu: each row is a process start that is refused at once
# (its time limit is generous for a loaded machine), so it runs beside the computing tests.
add_test(NAME bad_input COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_bad_input.py)
set_tests_properties(bad_input PROPERTIES ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin"
                     TIMEOUT 600)

foreach(dir nn learner actor service explain deploy repro frozen pool metrics)
  add_subdirectory(${dir})
endforeach()

# The include rules of docs/architecture.md, and the checker's own self-test.
add_test(NAME include_rules COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check_includes.py
         ${PROJECT_SOURCE_DIR})
add_test(NAME include_rules_self_test
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check_includes.py --self-test)
# Every C++ source formatted as .clang-format says (clang-format --dry-run --Werror).
add_test(NAME format COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_format.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})

add_test(NAME trace_matches_independent_model COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/tools/trace_check.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(trace_matches_independent_model PROPERTIES
                     ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin" RESOURCE_LOCK cpu)

add_subdirectory(fuzz)

# docs/using-policies.md: examples/load_policy.py (torch.jit.load) and build/bin/load_policy
# (torch::jit::load) on a fresh export act as cotrain does (tests/examples; exit 77 = skipped
# without python3-torch).
add_test(NAME examples_load_policy
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/examples/test_load_policy.py)
set_tests_properties(examples_load_policy PROPERTIES
                     ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin" SKIP_RETURN_CODE 77
                     TIMEOUT 300 RESOURCE_LOCK cpu)

# The images built and run (issue 36): scripts/container_test.sh builds docker/Dockerfile.prebuilt
# with podman from build/bin, trains a short run in a learner and two actor containers and checks
# /metrics and the exports from the host. Skipped (exit 77) where podman cannot run: not root, no
# podman or no runc. No RESOURCE_LOCK cpu: most of its time is debootstrap (first run only), the
# image build and container starts; the training itself is a few seconds of 2048 steps.
add_test(NAME container COMMAND ${PROJECT_SOURCE_DIR}/scripts/container_test.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(container PROPERTIES
                     ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin;COTRAIN_CONTAINER_CACHE=${CMAKE_BINARY_DIR}/container"
                     LABELS deploy SKIP_RETURN_CODE 77 TIMEOUT 420 RESOURCE_LOCK host_ports)

# Issue 36: the metrics through prometheus-cpp, checked by Debian's own Prometheus server and
# promtool against a short learner + actor run (skipped, exit 77, without them).
add_test(NAME prometheus_scrape
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/metrics/test_prometheus_scrape.py)
set_tests_properties(prometheus_scrape PROPERTIES ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin"
                     SKIP_RETURN_CODE 77 TIMEOUT 300 RESOURCE_LOCK cpu)
