#!/usr/bin/env bash
# Configures (Release by default) and builds cotrain into build/, binaries in build/bin/.
# Usage: scripts/build.sh [extra cmake -D options...]
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
for a in "$@"; do
  case "$a" in
    -*) ;;
    *) echo "build.sh: error: '$a' is not a cmake option (expected e.g. -DNAME=VALUE; see build.sh --help)" >&2
       exit 2 ;;
  esac
done
cd "$(dirname "$0")/.."
BUILD_DIR=${COTRAIN_BUILD_DIR:-build}
JOBS=${COTRAIN_JOBS:-2}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE="${CMAKE_BUILD_TYPE:-Release}" "$@" >/dev/null
cmake --build "$BUILD_DIR" -j"$JOBS"
