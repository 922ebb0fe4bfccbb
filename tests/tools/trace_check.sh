#!/usr/bin/env bash
# Writes traces with the built binary and checks them with the independent Python model.
set -euo pipefail
bin=${COTRAIN_BIN:-build/bin}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$bin/cotrain" rollout --observer p --target p --episodes 3 --seed 2 --trace "$dir/pp.csv" >/dev/null
"$bin/cotrain" rollout --observer random --target random --episodes 4 --seed 5 --trace "$dir/rr.csv" >/dev/null
"$bin/cotrain" rollout --observer p --target random --episodes 2 --seed 9 --trace "$dir/pr.csv" >/dev/null
for f in pp rr pr; do /usr/bin/python3 tests/tools/check_trace.py "$dir/$f.csv"; done
