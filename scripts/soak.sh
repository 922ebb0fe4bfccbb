#!/usr/bin/env bash
# Soak test: trains for MINUTES with one cotrain-learner and 4 cotrain-actor
# processes on 127.0.0.1 while
#   * every 30 s a random actor is killed with SIGKILL and started again, and
#   * once, at half time, the learner is killed with SIGKILL and restarted with --resume
#     (the running actors must reconnect by themselves),
# then stops the learner with SIGTERM (it checkpoints and tells the actors to stop) and checks:
#   1. exits: the final learner exits 0 and every actor process that was not killed on purpose
#      exits 0 (by the learner's Stop); every killed one died of SIGKILL (137).
#   2. counts add up, with R = env steps the learner took off its queue, T = trained, D = dropped
#      for policy lag, U = received but unused at the stop (a batch in progress):
#      a. the final learner process's summary line: R = T + D + U;
#      b. the run's totals in the final checkpoint's state.json (both learner processes, minus the
#         work lost with the learner's kill): received_steps = env_steps + dropped_steps + U;
#      c. metrics.csv holds iterations 1..N, each once and in order, with N and the last env_steps
#         equal to the final checkpoint's iterations and env_steps (counters continued over the
#         resume), and the lost iterations (rows removed on resume) at most checkpoint_every;
#   3. the final checkpoint loads and exports: `cotrain export --checkpoint RUN_DIR --out-dir ...`
#      exits 0 and writes observer.pt and target.pt.
# Prints the figures and exits nonzero with a message naming the first failed check.
# Usage: scripts/soak.sh MINUTES [--out DIR] [--actors N] [--envs E] [--seed K]
# Environment: COTRAIN_BUILD_DIR (default build; the binaries must be built).
set -euo pipefail
cd "$(dirname "$0")/.."

usage() { sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; }
die() { echo "soak: FAIL: $*" >&2; exit 1; }
# Bad input: one line on stderr, exit 2, before anything is made or started.
bad() { echo "soak.sh: error: $*" >&2; exit 2; }
[ $# -ge 1 ] || bad "MINUTES is required (see soak.sh --help)"
case "$1" in -h|--help) usage; exit 0 ;; esac
MINUTES=$1; shift
OUT=""
ACTORS=4
ENVS=32
SEED=$RANDOM
KILL_EVERY_S=30
while [ $# -gt 0 ]; do
  case "$1" in
    --out|--actors|--envs|--seed) [ $# -ge 2 ] || bad "$1 needs a value (see soak.sh --help)" ;;&
    --out) OUT=$2; shift 2 ;;
    --actors) ACTORS=$2; shift 2 ;;
    --envs) ENVS=$2; shift 2 ;;
    --seed) SEED=$2; shift 2 ;;
    -h|--help) usage; exit 0 ;;
    *) bad "unknown argument '$1' (see soak.sh --help)" ;;
  esac
done
/usr/bin/python3 -c "import sys; m = float(sys.argv[1]); sys.exit(0 if 0 < m <= 24 * 60 else 1)" \
  "$MINUTES" 2>/dev/null || bad "MINUTES must be a number in (0, 1440], got '$MINUTES'"
case "$ACTORS" in ''|*[!0-9]*|0*) bad "--actors must be a positive integer (no leading zeros), got '$ACTORS'" ;; esac
case "$ENVS" in ''|*[!0-9]*|0*) bad "--envs must be a positive integer (no leading zeros), got '$ENVS'" ;; esac
case "$SEED" in ''|*[!0-9]*|0[0-9]*) bad "--seed must be a whole number 0 or more (no leading zeros), got '$SEED'" ;; esac
[ "${#SEED}" -le 9 ] || bad "--seed must be at most 999999999, got '$SEED'"
[ -z "$OUT" ] || [ ! -e "$OUT" ] || [ -d "$OUT" ] || bad "--out '$OUT' exists and is not a directory"
BIN=${COTRAIN_BUILD_DIR:-build}/bin
for b in cotrain-learner cotrain-actor cotrain; do
  [ -x "$BIN/$b" ] || bad "$BIN/$b is missing; run ./scripts/build.sh first"
done
OUT=${OUT:-$(mktemp -d /tmp/cotrain-soak.XXXXXX)}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
RUN=$OUT/run
rm -rf "$RUN" "$OUT/export" "$OUT"/*.log
CKPT_EVERY=5
CONFIG=$OUT/config.yaml
# The default config with frequent checkpoints (at most one interval is lost with the learner).
sed "s/^  checkpoint_every: .*/  checkpoint_every: $CKPT_EVERY/" configs/default.yaml > "$CONFIG"
grep -q "^  checkpoint_every: $CKPT_EVERY\$" "$CONFIG" || die "cannot set checkpoint_every in $CONFIG"
STEPS=1000000000  # never reached: the soak ends by time
PORT=$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
ADDR=127.0.0.1:$PORT
TOTAL_S=$(/usr/bin/python3 -c "print(int(float('$MINUTES') * 60))")
echo "soak: $MINUTES min, $ACTORS actors x $ENVS envs, learner on $ADDR, seed $SEED, out $OUT"

RANDOM=$SEED
LEARNER_PID=""
ACTOR_PIDS=()
ACTOR_RUNS=()   # per slot: how many processes it has had
KILLED=()       # pids killed on purpose
cleanup() {
  trap - EXIT INT TERM
  [ -n "$LEARNER_PID" ] && kill -KILL "$LEARNER_PID" 2>/dev/null || true
  for p in "${ACTOR_PIDS[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
trap 'echo "soak: interrupted" >&2; exit 130' INT TERM

start_learner() {  # $1: log name, $2...: extra args
  local log=$1; shift
  "$BIN/cotrain-learner" --config "$CONFIG" --listen "$ADDR" --run-dir "$RUN" --steps "$STEPS" \
    "$@" >"$OUT/$log" 2>&1 &
  LEARNER_PID=$!
}
start_actor() {  # $1: slot
  local i=$1 n=${ACTOR_RUNS[$1]:-0}
  ACTOR_RUNS[$i]=$((n + 1))
  "$BIN/cotrain-actor" --learner "$ADDR" --envs "$ENVS" --seed $((SEED * 1000 + i * 100 + n)) \
    --give-up-after 120 >"$OUT/actor-$i-$n.log" 2>&1 &
  ACTOR_PIDS[$i]=$!
}
# Sets RC to the exit status of a child of this shell (waits for it; 128 + signal if killed).
# Not in $(...): a subshell cannot wait for its parent's children.
reap() { RC=0; wait "$1" 2>/dev/null || RC=$?; }
# True while the process runs (a zombie, exited but not reaped, counts as gone).
alive() { [ -e "/proc/$1/stat" ] && ! grep -q '^[0-9]* (.*) Z' "/proc/$1/stat" 2>/dev/null; }

T0=$(date +%s)
now() { echo $(( $(date +%s) - T0 )); }
start_learner learner-1.log
for i in $(seq 0 $((ACTORS - 1))); do start_actor "$i"; done
HALF=$((TOTAL_S / 2))
NEXT_KILL=$KILL_EVERY_S
LEARNER_KILLED=0
ACTOR_KILLS=0
while [ "$(now)" -lt "$TOTAL_S" ]; do
  sleep 1
  t=$(now)
  if ! alive "$LEARNER_PID"; then
    reap "$LEARNER_PID"
    die "the learner exited by itself at ${t}s (exit $RC), see $OUT/learner-*.log"
  fi
  if [ "$LEARNER_KILLED" = 0 ] && [ "$t" -ge "$HALF" ]; then
    iters=$(($(wc -l < "$RUN/metrics.csv" 2>/dev/null || echo 1) - 1))
    echo "soak: ${t}s: kill -9 the learner (pid $LEARNER_PID, $iters iterations so far) and resume"
    kill -KILL "$LEARNER_PID"
    reap "$LEARNER_PID"
    [ "$RC" = 137 ] || die "the killed learner exited $RC, not 137"
    start_learner learner-2.log --resume
    LEARNER_KILLED=1
  fi
  if [ "$t" -ge "$NEXT_KILL" ]; then
    NEXT_KILL=$((NEXT_KILL + KILL_EVERY_S))
    i=$((RANDOM % ACTORS))
    p=${ACTOR_PIDS[$i]}
    if ! alive "$p"; then
      reap "$p"
      die "actor $i (pid $p) exited by itself (exit $RC), see $OUT/actor-$i-*.log"
    fi
    echo "soak: ${t}s: kill -9 actor $i (pid $p) and start it again"
    kill -KILL "$p"
    reap "$p"
    [ "$RC" = 137 ] || die "the killed actor $i exited $RC, not 137"
    KILLED+=("$p")
    ACTOR_KILLS=$((ACTOR_KILLS + 1))
    start_actor "$i"
  fi
done
[ "$LEARNER_KILLED" = 1 ] || die "the learner kill never happened (MINUTES too small?)"

echo "soak: $(now)s: SIGTERM the learner (checkpoint, Stop to the actors)"
kill -TERM "$LEARNER_PID"
for _ in $(seq 1 600); do alive "$LEARNER_PID" || break; sleep 0.1; done
alive "$LEARNER_PID" && die "the learner did not exit within 60 s of SIGTERM"
reap "$LEARNER_PID"; LEARNER_PID=""
[ "$RC" = 0 ] || die "the learner exited $RC after SIGTERM, see $OUT/learner-2.log"
for i in $(seq 0 $((ACTORS - 1))); do
  p=${ACTOR_PIDS[$i]}
  for _ in $(seq 1 300); do alive "$p" || break; sleep 0.1; done
  alive "$p" && die "actor $i (pid $p) still runs 30 s after the learner stopped"
  reap "$p"
  [ "$RC" = 0 ] || die "actor $i (pid $p) exited $RC, not 0; see $OUT/actor-$i-*.log"
done
ACTOR_PIDS=()
echo "soak: every process exited as expected: learner 0, $ACTORS actors 0, $ACTOR_KILLS actors and 1 learner killed (137)"

# The checks of counts (2a-2c); prints the figures.
/usr/bin/python3 - "$RUN" "$OUT/learner-2.log" "$CKPT_EVERY" <<'EOF' || die "counts do not add up (see above)"
import csv, json, os, re, sys
run, log_path, ckpt_every = sys.argv[1], sys.argv[2], int(sys.argv[3])
log = open(log_path).read()
fail = []
m = re.search(r"learner done \((.*?)\): (\d+) iterations, version (\d+), (\d+) env steps trained in "
              r"([\d.]+) s .*?received (\d+) fragments / (\d+) steps: trained (\d+), dropped for "
              r"policy lag (\d+) \((\d+) steps\), unused at the end (\d+) \((\d+) steps\); (\d+) "
              r"fragments discarded.*?refused (\d+) messages; (\d+) actor sessions ended before "
              r"the stop, (\d+) broken", log, re.S)
if not m:
    sys.exit("soak: no summary line in " + log_path)
(reason, iters2, version, trained2, secs2, frags_recv, recv2, frags_trained, frags_dropped,
 dropped2, frags_unused, unused2, discarded, refused, ended_early, broken) = m.groups()
recv2, trained2, dropped2, unused2 = map(int, (recv2, trained2, dropped2, unused2))
print(f"soak: learner-2 ({reason}): received {recv2} = trained {trained2} + dropped {dropped2} "
      f"+ unused {unused2} env steps; {discarded} fragments discarded at the stop, {refused} "
      f"refused, {ended_early} actor sessions ended early, {broken} broken")
if recv2 != trained2 + dropped2 + unused2:
    fail.append("2a: learner-2 received != trained + dropped + unused")
res = re.search(r"resumed from (\S+) \(iteration (\d+)", log)
if not res:
    sys.exit("soak: learner-2 did not resume (no 'resumed from' in its log)")
resumed_it = int(res.group(2))
lost = re.search(r"removed (\d+) metrics.csv rows", log)
lost_iters = int(lost.group(1)) if lost else 0
ckpts = sorted(d for d in os.listdir(os.path.join(run, "checkpoints")) if d.startswith("ckpt-"))
final = os.path.join(run, "checkpoints", ckpts[-1])
st = json.load(open(os.path.join(final, "state.json")))
c, x = st["counters"], st.get("extra", {})
print(f"soak: run totals ({ckpts[-1]}): received {x.get('received_steps')} = trained "
      f"{c['env_steps']} + dropped {x.get('dropped_steps')} + unused {unused2}; "
      f"{c['iterations']} iterations, version {st['version']}, {c['episodes']} episodes")
if x.get("received_steps") != c["env_steps"] + x.get("dropped_steps", -1) + unused2:
    fail.append("2b: run received_steps != env_steps + dropped_steps + unused")
rows = list(csv.DictReader(open(os.path.join(run, "metrics.csv"))))
its = [int(r["iteration"]) for r in rows]
if its != list(range(1, len(its) + 1)):
    fail.append("2c: metrics.csv iterations are not 1..N in order")
if its and its[-1] != c["iterations"]:
    fail.append(f"2c: metrics.csv ends at iteration {its[-1]}, the checkpoint at {c['iterations']}")
if rows and int(rows[-1]["env_steps"]) != c["env_steps"]:
    fail.append("2c: metrics.csv's last env_steps differs from the checkpoint's")
if any(int(b["env_steps"]) <= int(a["env_steps"]) for a, b in zip(rows, rows[1:])):
    fail.append("2c: env_steps do not increase")
if int(st["version"]) != c["iterations"]:
    fail.append("2c: version != iterations")
if lost_iters > ckpt_every:
    fail.append(f"2c: {lost_iters} iterations lost with the learner, more than {ckpt_every}")
secs = float(rows[-1]["elapsed_s"]) if rows else 0.0
print(f"soak: learner kill: resumed from iteration {resumed_it}, {lost_iters} iterations "
      f"({lost_iters * 4096} env steps at batch 4096) redone; metrics.csv {len(rows)} rows, "
      f"{c['env_steps']} env steps trained in {secs:.0f} s of training wall time")
for f in fail:
    print("soak: FAIL " + f, file=sys.stderr)
sys.exit(1 if fail else 0)
EOF

"$BIN/cotrain" export --checkpoint "$RUN" --out-dir "$OUT/export" >"$OUT/export.log" 2>&1 ||
  die "cotrain export of the final checkpoint failed, see $OUT/export.log"
[ -s "$OUT/export/observer.pt" ] && [ -s "$OUT/export/target.pt" ] ||
  die "cotrain export wrote no observer.pt/target.pt"
echo "soak: the final checkpoint loads and exports ($OUT/export/observer.pt, target.pt)"
echo "soak: PASS ($MINUTES min, $ACTOR_KILLS actor kills, 1 learner kill and resume)"
