# Static checks of the deployment files (docker/Dockerfile, docker/compose.yaml, docker/k8s/**,
# the entrypoints), with negative self-tests on mutated copies. Needs only /usr/bin/python3 with
# Debian's python3-yaml; no Docker engine, no cluster.
add_test(NAME deploy_manifests COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check_manifests.py
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_manifests PROPERTIES TIMEOUT 300 LABELS deploy)

# Multi-host test on one machine (scripts/cluster_test.sh): learner and two actor hosts in network
# namespaces of its own, TLS + token, one actor's link cut and restored mid-run. Needs root (CI runs
# as root); elsewhere it exits 77 and CTest reports it as skipped, not passed. It mostly waits, so it
# does not take the cpu lock (tests/CMakeLists.txt) and runs beside the computing tests.
add_test(NAME cluster_netns COMMAND ${PROJECT_SOURCE_DIR}/scripts/cluster_test.sh
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(cluster_netns PROPERTIES
                     ENVIRONMENT "COTRAIN_BIN=${CMAKE_BINARY_DIR}/bin"
                     SKIP_RETURN_CODE 77 TIMEOUT 600)
