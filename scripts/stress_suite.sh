#!/usr/bin/env bash
# The suite under load: runs ./scripts/test.sh RUNS times in a row (default 5) while a full -j2
# build of a clone of this repository's HEAD runs beside it, started over whenever it finishes.
# A test that races (a fixed sleep, a tight wall-clock bound, a port probed and reused) shows up
# here first. One summary line per run and per finished side build goes to stdout and to
# $OUT/summary.txt; each run's output to $OUT/run-<i>.log.
# Usage: scripts/stress_suite.sh [RUNS] [OUT_DIR]     (default OUT_DIR: /tmp/cotrain-stress)
# Exit status: 0 when every run passed, else 1.
set -uo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
RUNS=${1:-5}
OUT=${2:-/tmp/cotrain-stress}
# Bad input: one line on stderr, exit 2, before anything is made or started.
bad() { echo "stress_suite.sh: error: $*" >&2; exit 2; }
[ $# -le 2 ] || bad "unexpected argument '$3' (see stress_suite.sh --help)"
case "$RUNS" in
  -*[!0-9]*) bad "unknown option '$RUNS' (see stress_suite.sh --help)" ;;
  ''|*[!0-9]*|0|00*) bad "RUNS must be a whole number at least 1, got '$RUNS'" ;;
esac
[ "${#RUNS}" -le 6 ] || bad "RUNS must be at most 999999, got '$RUNS'"
[ ! -e "$OUT" ] || [ -d "$OUT" ] || bad "OUT_DIR '$OUT' exists and is not a directory"
mkdir -p "$OUT"
rm -f "$OUT/summary.txt" "$OUT/done"
SIDE="$OUT/side-clone"
rm -rf "$SIDE" && git clone -q "$(pwd)" "$SIDE" || { echo "stress_suite: cannot clone" >&2; exit 1; }
log() { echo "$*" | tee -a "$OUT/summary.txt"; }
# The side build, in its own process group so that it can be stopped as a whole.
setsid bash -c '
  n=0
  while [ ! -e "$1/done" ]; do
    n=$((n + 1)); rm -rf "$2/build"
    cmake -S "$2" -B "$2/build" -DCMAKE_BUILD_TYPE=Release >/dev/null 2>&1
    cmake --build "$2/build" -j2 >"$1/side-build.log" 2>&1
    echo "side build $n exit $? at $(date +%T)" >>"$1/summary.txt"
  done' _ "$OUT" "$SIDE" &
SIDE_PID=$!
stop_side() { touch "$OUT/done"; kill -- -"$SIDE_PID" 2>/dev/null; wait "$SIDE_PID" 2>/dev/null; }
trap stop_side EXIT
log "stress_suite: $RUNS runs of ./scripts/test.sh at $(git rev-parse --short HEAD), side build in $SIDE"
failed=0
for i in $(seq 1 "$RUNS"); do
  start=$(date +%s)
  ./scripts/test.sh >"$OUT/run-$i.log" 2>&1
  rc=$?
  [ "$rc" -eq 0 ] || failed=1
  log "run $i exit $rc after $(( $(date +%s) - start )) s, load $(cut -d' ' -f1-3 /proc/loadavg)," \
      "$(grep -E 'tests passed' "$OUT/run-$i.log" | tail -1)"
done
exit "$failed"
