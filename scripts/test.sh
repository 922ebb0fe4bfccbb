#!/usr/bin/env bash
# The whole test suite: installs missing Debian packages, builds Release into build/ with -j2,
# runs every test with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/deps.sh
./scripts/build.sh
cd build
ctest --output-on-failure -j1 "$@"
