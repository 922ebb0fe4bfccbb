#!/usr/bin/env bash
# Throughput against the number of actors on this machine (docs/cluster.md): for each N
# runs `scripts/train.sh --actors N --envs-per-actor E --steps S` into OUT/nN and prints one
# Markdown row per N from the learner's final summary: wall time, sampled and trained env steps/s,
# fragments dropped for policy lag, and the CPU share of the learner and of all actors (CPU seconds
# over wall seconds, 100% = one core).
# Usage: scripts/scaling.sh [--actors "1 2 4"] [--envs E] [--steps S] [--config FILE] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
ACTORS="1 2 4"
ENVS=64
STEPS=400000
CONFIG=configs/default.yaml
OUT=/tmp/cotrain-scaling
# Bad input: one line on stderr, exit 2, before anything is made or started.
bad() { echo "scaling.sh: error: $*" >&2; exit 2; }
whole() {  # NAME VALUE: a whole number >= 1
  [[ "$2" =~ ^[0-9]{1,18}$ ]] && (( 10#$2 >= 1 )) || bad "$1 must be a whole number at least 1, got '$2'"
}
while [[ $# -gt 0 ]]; do
  case "$1" in
    --actors|--envs|--steps|--config|--out) [[ $# -ge 2 ]] || bad "$1 needs a value (see scaling.sh --help)" ;;&
    --actors) ACTORS=$2; shift 2 ;;
    --envs) ENVS=$2; shift 2 ;;
    --steps) STEPS=$2; shift 2 ;;
    --config) CONFIG=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) bad "unknown argument '$1' (see scaling.sh --help)" ;;
  esac
done
[[ -n "${ACTORS// /}" ]] || bad "--actors must list at least one count, got '$ACTORS'"
for n in $ACTORS; do whole "--actors (each count)" "$n"; done
whole --envs "$ENVS"
whole --steps "$STEPS"
[[ -f "$CONFIG" ]] || bad "config file '$CONFIG' not found"
[[ ! -e "$OUT" || -d "$OUT" ]] || bad "--out '$OUT' exists and is not a directory"
mkdir -p "$OUT"
echo "| actors N | envs per actor | wall s | sampled steps/s | trained steps/s | dropped fragments | learner CPU % | actors CPU % |"
echo "|---|---|---|---|---|---|---|---|"
for n in $ACTORS; do
  d="$OUT/n$n"
  rm -rf "$d"
  t0=$(date +%s.%N)
  COTRAIN_SKIP_BUILD=1 ./scripts/train.sh --actors "$n" --envs-per-actor "$ENVS" --steps "$STEPS" \
    --config "$CONFIG" --run-dir "$d" >"$OUT/n$n.log" 2>&1 \
    || { echo "scaling: train.sh with $n actors failed, see $OUT/n$n.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  /usr/bin/python3 - "$d" "$n" "$ENVS" "$t0" "$t1" <<'EOF'
import glob, re, sys
d, n, envs, t0, t1 = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
wall = t1 - t0
log = open(f"{d}/learner.log").read()
m = re.search(r"received (\d+) fragments / (\d+) steps: trained (\d+), dropped for policy lag (\d+)", log)
done = re.search(r"(\d+) env steps trained in ([\d.]+) s", log)
cpu = re.search(r"learner CPU time: ([\d.]+) s user \+ ([\d.]+) s system", log)
if not (m and done and cpu):
    sys.exit(f"scaling: no final summary in {d}/learner.log")
run_s = float(done.group(2))
received, trained_steps = int(m.group(2)), int(done.group(1))
dropped = int(m.group(4))
actor_cpu = 0.0
for f in glob.glob(f"{d}/actor-*.log"):
    a = re.search(r"actor CPU time: ([\d.]+) s user \+ ([\d.]+) s system", open(f).read())
    if a:
        actor_cpu += float(a.group(1)) + float(a.group(2))
lcpu = float(cpu.group(1)) + float(cpu.group(2))
print(f"| {n} | {envs} | {wall:.1f} | {received / run_s:.0f} | {trained_steps / run_s:.0f} | "
      f"{dropped} of {m.group(1)} | {100 * lcpu / run_s:.0f} | {100 * actor_cpu / run_s:.0f} |")
EOF
done
