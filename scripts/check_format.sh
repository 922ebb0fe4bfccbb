#!/usr/bin/env bash
# Fails when a C++ source of the project is not formatted as .clang-format says, naming each file
# and the first lines that differ. `./scripts/check_format.sh --fix` formats them in place.
# Usage: scripts/check_format.sh [--fix]
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
cd "$(dirname "$0")/.."
CLANG_FORMAT="${CLANG_FORMAT:-clang-format}"
if ! command -v "$CLANG_FORMAT" > /dev/null; then
  echo "check_format: $CLANG_FORMAT not found (Debian package clang-format; ./scripts/deps.sh installs it)" >&2
  exit 2
fi
mapfile -t files < <(find common proto learner actor tools tests -name '*.h' -o -name '*.cc' | sort)
if [[ "${1:-}" == --fix ]]; then
  "$CLANG_FORMAT" -i "${files[@]}"
  echo "check_format: formatted ${#files[@]} files"
  exit 0
fi
bad=0
for f in "${files[@]}"; do
  if ! "$CLANG_FORMAT" --dry-run --Werror "$f" > /dev/null 2>&1; then
    echo "check_format: $f is not formatted (./scripts/check_format.sh --fix):"
    diff <("$CLANG_FORMAT" "$f") "$f" | head -8 | sed 's/^/  /' || true
    bad=$((bad + 1))
  fi
done
if (( bad > 0 )); then
  echo "check_format: $bad of ${#files[@]} files are not formatted" >&2
  exit 1
fi
echo "check_format: ${#files[@]} files formatted"
