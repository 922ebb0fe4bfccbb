# Static checks of the deployment files (docker/Dockerfile, docker/compose.yaml, docker/k8s/**,
# the entrypoints), with negative self-tests on mutated copies. Needs only /usr/bin/python3 with
# Debian's python3-yaml; no Docker engine, no cluster.
add_test(NAME deploy_manifests COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/check_manifests.py
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_manifests PROPERTIES TIMEOUT 300 LABELS deploy)
