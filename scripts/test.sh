#!/usr/bin/env bash
# The whole test suite: installs missing Debian packages, builds Release into build/ with -j2,
# checks the C++ formatting (.clang-format), runs every test with ctest.
#   ./scripts/test.sh               the whole suite
#   ./scripts/test.sh --sanitize    environment, config, policy, protocol and validation tests
#                                   under AddressSanitizer + UndefinedBehaviorSanitizer (build-asan/)
# Further arguments go to ctest (e.g. -R Ekf).
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
if [ "${1:-}" = "--sanitize" ] && [ $# -gt 1 ]; then
  echo "test.sh: error: --sanitize takes no further argument, got '$2' (see test.sh --help)" >&2
  exit 2
fi
cd "$(dirname "$0")/.."
./scripts/deps.sh
if [ "${1:-}" = "--sanitize" ]; then
  tests=(env_test config_test policy_test service_edge_test)
  fuzzers=(config fragment hello checkpoint)
  cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCOTRAIN_SANITIZE=ON >/dev/null
  cmake --build build-asan -j2 --target "${tests[@]}" "${fuzzers[@]/#/fuzz_}"
  export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
  export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1
  for t in "${tests[@]}"; do
    echo "== $t (ASan + UBSan)"
    build-asan/bin/"$t" --gtest_brief=1
  done
  for f in "${fuzzers[@]}"; do
    echo "== fuzz_$f corpus replay (ASan + UBSan)"
    build-asan/bin/fuzz_"$f" tests/fuzz/corpus/"$f" tests/fuzz/regressions/"$f"
  done
  echo "sanitize: all clean"
  exit 0
fi
./scripts/check_format.sh
./scripts/build.sh
# The libFuzzer targets (clang, build-fuzz/): CTest's fuzz_brief runs each for
# COTRAIN_CI_FUZZ_SECONDS (default 10) beside the computing tests.
./scripts/fuzz.sh --build-only
# -j2: the computing tests run one at a time (RESOURCE_LOCK cpu, tests/CMakeLists.txt), beside
# them the ones that mostly wait.
(cd build && ctest -j2 --output-on-failure "$@")
