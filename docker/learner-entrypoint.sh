#!/bin/sh
# Container entrypoint of the learner: runs `cotrain-learner ARGS...`, adding --resume when the run
# directory already holds a complete checkpoint (the run dir is a persistent volume, so a restarted
# or rescheduled pod continues the run instead of starting it again).
#
#   learner-entrypoint.sh [cotrain-learner flags...]
# With no flags: --config $COTRAIN_CONFIG --listen $COTRAIN_LISTEN --run-dir $COTRAIN_RUN_DIR.
# Flags are passed through unchanged; --run-dir is read from them to find the checkpoints.
#
# A complete checkpoint is RUN_DIR/checkpoints/ckpt-*/ holding the COMPLETE marker (written last)
# and every file next to it (common/nn/checkpoint_files.h). The learner itself picks the latest
# complete one and skips partial ones.
#
# When the learner exits 0 having written RUN_DIR/BUDGET_REACHED (the group stopped at the step
# budget, and rank 0 has checkpointed and exported) this script writes RUN_DIR/DONE;
# a later start with DONE present exits 0 at once instead of retraining (the orchestrator restarts
# exited containers). Every rank does so in its own run dir (its own volume), so once the run is
# complete no rank r > 0 waits at the rendezvous for a rank 0 that will not come. Set
# COTRAIN_FORCE_START=1, or remove DONE from every rank's volume, to start anyway (e.g. after
# raising the step budget).
#
# Learner ranks (docs/cluster.md, "Learner ranks"): with COTRAIN_WORLD_SIZE=N > 1 and no
# --world-size flag, this replica is rank R = the number after the last '-' of its name (POD_NAME,
# else the hostname: cotrain-learner-0, -1, ... of a StatefulSet), and
#   --world-size N --rank R --rendezvous $COTRAIN_RENDEZVOUS [--group-host $POD_IP]
# are added (COTRAIN_RENDEZVOUS default cotrain-learner-0.cotrain-learner-headless:29400, rank 0's
# stable name). Only rank 0 keeps checkpoints; the other ranks take its state at every start.
set -eu

if [ "$#" -eq 0 ]; then
  set -- --config "${COTRAIN_CONFIG:-/opt/cotrain/configs/default.yaml}" \
         --listen "${COTRAIN_LISTEN:-0.0.0.0:50051}" \
         --run-dir "${COTRAIN_RUN_DIR:-/var/lib/cotrain/run}"
fi

run_dir=""
resume=0
prev=""
for a in "$@"; do
  case "$prev" in --run-dir) run_dir=$a ;; esac
  case "$a" in
    --run-dir=*) run_dir=${a#--run-dir=} ;;
    --resume) resume=1 ;;
  esac
  prev=$a
done
world=${COTRAIN_WORLD_SIZE:-1}
case "$world" in ''|*[!0-9]*) echo "learner-entrypoint: COTRAIN_WORLD_SIZE '$world' is not a positive integer" >&2; exit 2 ;; esac
has_world=0
rank=0
prev=""
for a in "$@"; do
  case "$a" in --world-size|--world-size=*) has_world=1 ;; --rank=*) rank=${a#--rank=} ;; esac
  case "$prev" in --rank) rank=$a ;; esac
  prev=$a
done
if [ "$world" -gt 1 ] && [ "$has_world" = 0 ]; then
  name=${POD_NAME:-$(uname -n)}
  rank=${name##*-}
  case "$rank" in
    ''|*[!0-9]*)
      echo "learner-entrypoint: COTRAIN_WORLD_SIZE=$world but the name '$name' does not end in -RANK" \
           "(a StatefulSet pod name such as cotrain-learner-1)" >&2
      exit 2 ;;
  esac
  if [ "$rank" -ge "$world" ]; then
    echo "learner-entrypoint: rank $rank (from '$name') is outside 0..$((world - 1)):" \
         "COTRAIN_WORLD_SIZE ($world) must equal the StatefulSet's replicas" >&2
    exit 2
  fi
  set -- "$@" --world-size "$world" --rank "$rank" \
    --rendezvous "${COTRAIN_RENDEZVOUS:-cotrain-learner-0.cotrain-learner-headless:29400}"
  [ -z "${POD_IP:-}" ] || set -- "$@" --group-host "$POD_IP"
fi

if [ -z "$run_dir" ]; then
  echo "learner-entrypoint: no --run-dir given" >&2
  exit 2
fi

complete_checkpoint() {
  for d in "$1"/checkpoints/ckpt-*; do
    [ -d "$d" ] || continue
    ok=1
    for f in COMPLETE state.json config.yaml observer_model.pt observer_optim.pt \
             target_model.pt target_optim.pt; do
      [ -s "$d/$f" ] || ok=0
    done
    if [ "$ok" = 1 ]; then echo "$d"; return 0; fi
  done
  return 1
}

if [ -e "$run_dir/DONE" ] && [ "${COTRAIN_FORCE_START:-0}" != 1 ]; then
  echo "learner-entrypoint: run in $run_dir is complete ($run_dir/DONE); exports in $run_dir/export." \
       "Scale the learner to 0, or set COTRAIN_FORCE_START=1 to start it again." >&2
  exit 0
fi

if [ "$resume" = 0 ] && ckpt=$(complete_checkpoint "$run_dir"); then
  echo "learner-entrypoint: complete checkpoint found ($ckpt...); starting with --resume" >&2
  set -- "$@" --resume
fi

# Only this start's learner may mark the budget (it removes the marker itself too).
rm -f "$run_dir/BUDGET_REACHED"
echo "learner-entrypoint: cotrain-learner $*" >&2
# Not exec: the exit status decides DONE. Forward SIGTERM/SIGINT so the learner checkpoints and
# exits cleanly when the pod is stopped.
cotrain-learner "$@" &
child=$!
trap 'kill -TERM "$child" 2>/dev/null || true' TERM INT
rc=0
wait "$child" || rc=$?
while kill -0 "$child" 2>/dev/null; do
  rc=0
  wait "$child" || rc=$?
done
if [ "$rc" = 0 ] && [ -e "$run_dir/BUDGET_REACHED" ]; then
  date -u +%Y-%m-%dT%H:%M:%SZ > "$run_dir/DONE"
  if [ "$rank" = 0 ]; then
    echo "learner-entrypoint: step budget reached, exports in $run_dir/export" >&2
  else
    echo "learner-entrypoint: step budget reached (rank $rank; rank 0 keeps the run's files)" >&2
  fi
fi
exit "$rc"
