#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS each (default 60) on a copy of the committed corpus.
# Builds with clang into build-fuzz/. New crashes land in build-fuzz/artifacts/<target>/; add them
# to tests/fuzz/regressions/<target>/ once fixed so that ./scripts/test.sh replays them.
# Usage: scripts/fuzz.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${1:-60}
BUILD=${COTRAIN_FUZZ_BUILD_DIR:-build-fuzz}
if ! command -v clang++ >/dev/null; then
  echo "fuzz: clang++ is missing (Debian package clang)" >&2
  exit 2
fi
CC=clang CXX=clang++ cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCOTRAIN_FUZZ=ON >/dev/null
targets=(config fragment hello checkpoint)
cmake --build "$BUILD" -j2 --target "${targets[@]/#/fuzz_}" fuzz_make_seeds >/dev/null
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
