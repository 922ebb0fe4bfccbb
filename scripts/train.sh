#!/usr/bin/env bash
# Distributed co-training on this machine (docs/service.md): one cotrain-learner (or N learner
# ranks) and M cotrain-actor processes on 127.0.0.1. Builds first when the binaries are missing or
# older than the sources, shows the learner's progress, stops every process it started on exit or
# Ctrl-C and returns the learner's exit status.
# Usage: ./scripts/train.sh [--actors M] [--learners N] [--envs-per-actor E] [--steps S]
#                           [--config FILE] [--run-dir DIR] [--seed K] [--resume RUN_DIR] [--no-pin]
#   --learners N      N data-parallel learner ranks (docs/cluster.md, "Learner ranks"), one
#                     update thread each; actor i feeds rank i mod N, so M >= N. Rank 0 keeps the
#                     run (metrics.csv, checkpoints, export/); rank r logs to learner-rank-r.log.
#                     With at least N CPUs, rank r's update thread gets the r-th of them
#                     (cotrain-learner --rank-cpu; docs/cluster.md, "Ranks on one host").
#   --no-pin          leave the ranks' threads to the scheduler instead
#   --resume RUN_DIR  continue the run in RUN_DIR from its newest loadable checkpoint (the learner
#                     exits 1 with a message when there is none); give the same --steps/--config.
# Defaults (measured on 2 cores, docs/performance.md): 1 learner, 1 actor with the config's
# train.num_envs env copies (128 in configs/default.yaml; 64 when the file does not set it).
# Environment: COTRAIN_BUILD_DIR (default build), COTRAIN_SKIP_BUILD=1 to never build.
set -euo pipefail
cd "$(dirname "$0")/.."

ACTORS=1
LEARNERS=1
ENVS=""
STEPS=""
CONFIG=configs/default.yaml
RUN_DIR=""
SEED=""
RESUME=0
PIN=1
usage() { sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; }
# Bad input: one line on stderr, exit 2, before anything is built, started or created.
die() { echo "train.sh: error: $*" >&2; exit 2; }
need() { [ "$1" -ge 2 ] || die "$2 needs a value (see train.sh --help)"; }
# whole NAME VALUE LEAST: VALUE must be a whole number >= LEAST.
whole() {
  local want="at least $3"
  [ "$3" != 0 ] || want="0 or more"
  case "$2" in ''|*[!0-9]*) die "$1 must be a whole number $want, got '$2'" ;; esac
  [ "${#2}" -le 18 ] && [ "$2" -ge "$3" ] || die "$1 must be a whole number $want, got '$2'"
}
while [ $# -gt 0 ]; do
  case "$1" in
    --actors) need $# "$1"; ACTORS=$2; shift 2 ;;
    --learners) need $# "$1"; LEARNERS=$2; shift 2 ;;
    --envs-per-actor) need $# "$1"; ENVS=$2; ENVS_GIVEN=1; shift 2 ;;
    --steps) need $# "$1"; STEPS=$2; STEPS_GIVEN=1; shift 2 ;;
    --config) need $# "$1"; CONFIG=$2; shift 2 ;;
    --run-dir) need $# "$1"; RUN_DIR=$2; [ -n "$RUN_DIR" ] || die "--run-dir must not be empty"; shift 2 ;;
    --seed) need $# "$1"; SEED=$2; SEED_GIVEN=1; shift 2 ;;
    --resume) need $# "$1"; RUN_DIR=$2; RESUME=1; [ -n "$RUN_DIR" ] || die "--resume needs RUN_DIR"; shift 2 ;;
    --no-pin) PIN=0; shift ;;
    -h|--help) usage; exit 0 ;;
    *) die "unknown argument '$1' (see train.sh --help)" ;;
  esac
done
whole --actors "$ACTORS" 1
whole --learners "$LEARNERS" 1
[ -z "${STEPS_GIVEN:-}" ] || whole --steps "$STEPS" 1
[ -z "${SEED_GIVEN:-}" ] || whole --seed "$SEED" 0
if [ "$ACTORS" -lt "$LEARNERS" ]; then
  die "--actors $ACTORS < --learners $LEARNERS: every learner rank needs an actor"
fi
if [ ! -f "$CONFIG" ]; then
  if [ "$CONFIG" = configs/default.yaml ]; then
    echo "train.sh: $CONFIG not found; using the built-in defaults" >&2
    CONFIG=""
  else
    die "config file '$CONFIG' not found"
  fi
elif [ ! -r "$CONFIG" ]; then
  die "config file '$CONFIG' is not readable"
fi
if [ -z "${ENVS_GIVEN:-}" ]; then
  # train.num_envs of the config (our YAML layout: a top-level "train:" block, two-space keys).
  ENVS=64
  if [ -n "$CONFIG" ]; then
    FROM_CONFIG=$(awk '/^[^ #]/ { in_train = ($0 ~ /^train:/) }
                       in_train && /^  num_envs:/ { sub(/#.*/, ""); print $2; exit }' "$CONFIG")
    [ -n "$FROM_CONFIG" ] && ENVS=$FROM_CONFIG
  fi
fi
whole --envs-per-actor "$ENVS" 1
if [ "$RESUME" = 1 ] && [ ! -d "$RUN_DIR" ]; then
  die "--resume: run dir '$RUN_DIR' does not exist"
fi
if [ -n "$RUN_DIR" ] && [ -e "$RUN_DIR" ] && [ ! -d "$RUN_DIR" ]; then
  die "--run-dir '$RUN_DIR' exists and is not a directory"
fi
BUILD_DIR=${COTRAIN_BUILD_DIR:-build}
BIN=$BUILD_DIR/bin

# Build when a binary is missing or any source is newer than it.
needs_build() {
  [ "${COTRAIN_SKIP_BUILD:-0}" = 1 ] && return 1
  for b in cotrain-learner cotrain-actor; do
    [ -x "$BIN/$b" ] || return 0
  done
  local newer
  newer=$(find CMakeLists.txt common proto learner actor tools \
            \( -name '*.cc' -o -name '*.h' -o -name '*.proto' -o -name CMakeLists.txt \) \
            -newer "$BIN/cotrain-learner" -print -quit 2>/dev/null || true)
  [ -n "$newer" ]
}
if needs_build; then
  echo "train.sh: building into $BUILD_DIR (scripts/deps.sh, scripts/build.sh)"
  ./scripts/deps.sh
  ./scripts/build.sh
fi

# The config's contents (duplicate keys, values out of range), checked before any process starts.
if [ -n "$CONFIG" ] && [ -x "$BIN/cotrain" ]; then
  if ! CONFIG_ERR=$("$BIN/cotrain" config --config "$CONFIG" --print 2>&1 >/dev/null); then
    CONFIG_ERR=$(printf '%s\n' "$CONFIG_ERR" | grep -m1 . || true)
    die "${CONFIG_ERR#*: error: }"
  fi
fi
RUN_DIR=${RUN_DIR:-runs/$(date +%Y%m%d-%H%M%S)}

# Free ports: one per learner rank, and the ranks' rendezvous.
read -r -a PORTS <<< "$(/usr/bin/python3 -S -c '
import socket, sys
socks = [socket.socket() for _ in range(int(sys.argv[1]) + 1)]
for s in socks: s.bind(("127.0.0.1", 0))
print(" ".join(str(s.getsockname()[1]) for s in socks))' "$LEARNERS")"
mkdir -p "$RUN_DIR"
ADDR=127.0.0.1:${PORTS[0]}
RENDEZVOUS=127.0.0.1:${PORTS[$LEARNERS]}
# The CPUs this script may use (a container's or taskset's share, not the machine's), ascending.
read -r -a CPUS <<< "$(/usr/bin/python3 -S -c 'import os; print(" ".join(map(str, sorted(os.sched_getaffinity(0)))))')"
RANK_CPU=()  # rank r's --rank-cpu, when every rank gets a CPU of its own
if [ "$LEARNERS" -gt 1 ] && [ "$PIN" = 1 ] && [ "${#CPUS[@]}" -ge "$LEARNERS" ]; then
  RANK_CPU=("${CPUS[@]:0:$LEARNERS}")
fi

PIDS=()
LEARNER_PID=""
RANK_PIDS=()  # learner ranks 1 .. N-1
alive() { [ -e "/proc/$1/stat" ] && ! grep -q '^[0-9]* (.*) Z' "/proc/$1/stat" 2>/dev/null; }
any_alive() {
  local p
  for p in "$@"; do alive "$p" && return 0; done
  return 1
}
cleanup() {
  trap - EXIT INT TERM
  for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  # Up to 0.2 s for them to go (a run that ended normally has nothing left: no wait at all).
  for _ in $(seq 1 20); do any_alive "${PIDS[@]}" || break; sleep 0.01; done
  for p in "${PIDS[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true  # every process started here, the tee included (it ends at EOF)
  [ -n "${LOG_FIFO_DIR:-}" ] && rm -rf "$LOG_FIFO_DIR"
  return 0
}
on_signal() {
  # Ctrl-C / TERM: the learner checkpoints and stops its actors; then everything else goes.
  trap '' INT TERM  # a second signal (e.g. to the whole process group) must not cut this short
  echo "train.sh: stopping (the learner checkpoints first)" >&2
  if [ -n "$LEARNER_PID" ]; then
    for p in "$LEARNER_PID" "${RANK_PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "$LEARNER_PID" "${RANK_PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
  fi
  cleanup
  exit 130
}
trap cleanup EXIT
trap on_signal INT TERM

# Every rank's arguments; each rank adds its own --listen, --run-dir and (with ranks) --rank.
LEARNER_ARGS=()
[ -n "$CONFIG" ] && LEARNER_ARGS+=(--config "$CONFIG")
[ -n "$STEPS" ] && LEARNER_ARGS+=(--steps "$STEPS")
[ -n "$SEED" ] && LEARNER_ARGS+=(--seed "$SEED")
TEE_ARGS=()
if [ "$RESUME" = 1 ]; then
  LEARNER_ARGS+=(--resume)
  TEE_ARGS=(-a)  # keep the interrupted run's log
fi
RANK_ARGS=()  # rank 0's
if [ "$LEARNERS" -gt 1 ]; then
  LEARNER_ARGS+=(--world-size "$LEARNERS" --rendezvous "$RENDEZVOUS" --threads 1)
  RANK_ARGS=(--rank 0)
  echo "train.sh: $LEARNERS learner ranks on ports ${PORTS[*]:0:$LEARNERS}, rendezvous $RENDEZVOUS"
  if [ "${#RANK_CPU[@]}" -gt 0 ]; then
    RANK_ARGS+=(--rank-cpu "${RANK_CPU[0]}")
    echo "train.sh: the ranks' update threads on CPUs ${RANK_CPU[*]} (rank 0 first; --no-pin: anywhere)"
  elif [ "$PIN" = 1 ]; then
    echo "train.sh: $LEARNERS ranks on ${#CPUS[@]} CPUs: the ranks' threads run where the scheduler puts them"
  fi
fi
echo "train.sh: learner on $ADDR, $ACTORS actor(s) x $ENVS envs, run dir $RUN_DIR${CONFIG:+, config $CONFIG}"
START=$(date +%s%N)  # ns
# The learner's output goes through a FIFO to a tee of our own (not a process substitution, which
# bash does not wait for): the script returns only after the last line of learner.log is written.
LOG_FIFO_DIR=$(mktemp -d)
mkfifo "$LOG_FIFO_DIR/learner"
# The tee ignores Ctrl-C (sent to the whole group), so that the learner's last lines still arrive.
(trap '' INT TERM; exec tee "${TEE_ARGS[@]}" "$RUN_DIR/learner.log" < "$LOG_FIFO_DIR/learner") &
TEE_PID=$!
"$BIN/cotrain-learner" --listen "$ADDR" --run-dir "$RUN_DIR" "${LEARNER_ARGS[@]}" "${RANK_ARGS[@]}" \
  > "$LOG_FIFO_DIR/learner" 2>&1 &
LEARNER_PID=$!
PIDS+=("$LEARNER_PID")
[ "$RESUME" = 1 ] || rm -f "$RUN_DIR"/actor-*.log "$RUN_DIR"/learner-rank-*.log
for r in $(seq 1 $((LEARNERS - 1))); do
  # Ranks 1.. keep no files of the run (rank 0 does): their run dirs stay empty.
  "$BIN/cotrain-learner" --listen "127.0.0.1:${PORTS[$r]}" --run-dir "$RUN_DIR/rank-$r" \
    "${LEARNER_ARGS[@]}" --rank "$r" ${RANK_CPU[$r]:+--rank-cpu "${RANK_CPU[$r]}"} \
    >> "$RUN_DIR/learner-rank-$r.log" 2>&1 &
  RANK_PIDS+=("$!")
  PIDS+=("$!")
done
BASE_SEED=${SEED:-0}
# Every actor knows every rank's address; actor i's home is rank (i-1) mod N, and it moves on to the
# next rank when its own stays unreachable.
ALL=""
for r in $(seq 0 $((LEARNERS - 1))); do ALL+="${ALL:+,}127.0.0.1:${PORTS[$r]}"; done
for i in $(seq 1 "$ACTORS"); do
  "$BIN/cotrain-actor" --learner "$ALL" --learner-start $(((i - 1) % LEARNERS)) --envs "$ENVS" \
    --seed $((BASE_SEED * 1000 + i * 100003)) --give-up-after 60 >> "$RUN_DIR/actor-$i.log" 2>&1 &
  PIDS+=("$!")
done

set +e
wait "$LEARNER_PID"
RC=$?
for r in "${!RANK_PIDS[@]}"; do
  wait "${RANK_PIDS[$r]}"
  rc=$?
  if [ "$rc" != 0 ]; then
    echo "train.sh: learner rank $((r + 1)) exited $rc (see $RUN_DIR/learner-rank-$((r + 1)).log)" >&2
    [ "$RC" = 0 ] && RC=$rc
  fi
done
set -e
END=$(date +%s%N)
# Actors exit by themselves on the learner's Stop; give them up to 2.5 s, then cleanup() ends them.
for _ in $(seq 1 250); do any_alive "${PIDS[@]:1}" || break; sleep 0.01; done
wait "$TEE_PID" 2>/dev/null || true
TENTHS=$(((END - START + 50000000) / 100000000))
echo "train.sh: learner exited $RC after $((TENTHS / 10)).$((TENTHS % 10)) s; run dir $RUN_DIR"
exit "$RC"
