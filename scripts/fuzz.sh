#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS each (default 60) on a copy of the committed corpus.
# Builds with clang into build-fuzz/. New crashes land in build-fuzz/artifacts/<target>/; add them
# to tests/fuzz/regressions/<target>/ once fixed so that ./scripts/test.sh replays them.
# Usage: scripts/fuzz.sh [SECONDS]      build, then run each target for SECONDS
#        scripts/fuzz.sh --build-only   only build (scripts/test.sh, before ctest)
#        scripts/fuzz.sh --no-build S   only run, on what was built (CTest fuzz_brief); exit 77,
#                                       reported as skipped, when the targets were not built
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
cd "$(dirname "$0")/.."
BUILD_STEP=1
RUN_STEP=1
case "${1:-}" in
  --build-only) RUN_STEP=0; shift ;;
  --no-build) BUILD_STEP=0; shift ;;
esac
# Bad input: one line on stderr, exit 2, before anything is built.
bad() { echo "fuzz.sh: error: $*" >&2; exit 2; }
if [[ $RUN_STEP -eq 0 ]]; then
  [[ $# -eq 0 ]] || bad "--build-only takes no further argument, got '$1' (see fuzz.sh --help)"
fi
[[ $# -le 1 ]] || bad "unexpected argument '$2' (see fuzz.sh --help)"
SECONDS_EACH=${1:-60}
case "$SECONDS_EACH" in
  -*[!0-9]*|--*) bad "unknown option '$SECONDS_EACH' (see fuzz.sh --help)" ;;
  ''|*[!0-9]*|0|00*) bad "SECONDS must be a whole number at least 1, got '$SECONDS_EACH'" ;;
esac
[[ ${#SECONDS_EACH} -le 9 ]] || bad "SECONDS must be at most 999999999, got '$SECONDS_EACH'"
BUILD=${COTRAIN_FUZZ_BUILD_DIR:-build-fuzz}
if ! command -v clang++ >/dev/null; then
  bad "clang++ is missing (Debian package clang)"
fi
targets=(config fragment hello checkpoint)
if [[ $BUILD_STEP -eq 1 ]]; then
  CC=clang CXX=clang++ cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCOTRAIN_FUZZ=ON >/dev/null
  cmake --build "$BUILD" -j2 --target "${targets[@]/#/fuzz_}" fuzz_make_seeds >/dev/null
fi
[[ $RUN_STEP -eq 1 ]] || exit 0
for t in "${targets[@]}"; do
  if [[ ! -x "$BUILD/bin/fuzz_$t" ]]; then
    echo "fuzz: $BUILD/bin/fuzz_$t not built (scripts/fuzz.sh --build-only); not run" >&2
    exit 77
  fi
done
status=0
for t in "${targets[@]}"; do
  work="$BUILD/corpus/$t"
  mkdir -p "$work" "$BUILD/artifacts/$t"
  cp -n tests/fuzz/corpus/$t/* "$work"/ 2>/dev/null || true
  cp -n tests/fuzz/regressions/$t/* "$work"/ 2>/dev/null || true
  echo "fuzz: $t for ${SECONDS_EACH}s"
  if ! "$BUILD/bin/fuzz_$t" -max_total_time="$SECONDS_EACH" -timeout=10 -rss_limit_mb=2048 \
      -artifact_prefix="$BUILD/artifacts/$t/" -print_final_stats=1 "$work" \
      >"$BUILD/fuzz_$t.log" 2>&1; then
    echo "fuzz: $t FAILED, see $BUILD/fuzz_$t.log and $BUILD/artifacts/$t/" >&2
    status=1
  fi
  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" "$BUILD/fuzz_$t.log" | sed "s/^/fuzz: $t /" || true
done
exit $status
