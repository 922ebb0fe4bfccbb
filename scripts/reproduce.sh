#!/usr/bin/env bash
# Reproduces the paper's evaluation over independent training runs:
#   1. R training runs, seeds 1..R, into OUT/runs/run-K (scripts/train.sh when it is there and
#      works, else `cotrain train-local`), as many at a time as the cores allow;
#   2. per run the cross-play matrix observers {co-trained, p, random} x targets {co-trained, p,
#      random} with `cotrain eval --format json` (fixed seed, N episodes per cell);
#   3. generalisation: every run's co-trained observer and the P-controller observer against every
#      run's co-trained target and the P-controller target (OUT/crossrun.json, --cross-episodes per
#      cell): the adversary measure against observers a target never trained with;
#   3b. exploitability: per run, --exploit-seeds best responses of --exploit-steps steps each
#      (`cotrain exploit`, trained with --exploit-config): targets trained against the frozen
#      observer (OUT/runs/run-K/exploit-observer/) and observers trained against the frozen target
#      (.../exploit-target/); the same for the P-controller observer and target (OUT/exploit-p-*);
#   4. Tables 1-3 (OUT/table{1,2,3}.md, OUT/results.json) by scripts/repro_aggregate.py, the
#      sweep table (OUT/summary.md: wins over the P-controller per target, the adversary ratio,
#      critics' explained variance, the cross-run table) by scripts/sweep_table.py, the
#      median-return run, its episode trace (OUT/median_trace.csv) and the figures
#      OUT/training_curve.png, OUT/episode.png, OUT/crossplay.png.
# Resumable: a run with an export and an eval JSON is skipped; a run with an export only is
# evaluated; a partial run is resumed from its latest checkpoint (train-local --resume) or
# restarted. Parameters are recorded in OUT/params.txt; a rerun with different ones is refused.
# Environment: COTRAIN_BIN (default build/bin); COTRAIN_TRAIN_SH_ARGS, further arguments of
# scripts/train.sh with --trainer service (e.g. "--learners 2 --actors 2": learner ranks).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${COTRAIN_BIN:-$ROOT/build/bin}"
PY=/usr/bin/python3

usage() {
  cat <<EOF
Usage: scripts/reproduce.sh --runs R --steps S --out DIR [options]
  --runs R          independent training runs, seeds 1..R (required)
  --steps S         env steps per run (required)
  --out DIR         output directory (required)
  --config FILE     training/evaluation config YAML (default: configs/default.yaml)
  --episodes N      episodes per cross-play cell (default 50)
  --cross-episodes N  episodes per cell of the cross-run table (default: --episodes; 0 = off)
  --jobs J          training runs at a time (default: 1 with train.sh, else cores / train.num_threads)
  --trainer T       auto | service | local (default auto: service when scripts/train.sh works)
  --eval-seed K     base seed of the evaluation episodes (default 1000003; episode i = K + i)
  --seed-base B     run k is trained with seed B + k (default 0: seeds 1..R)
  --exploit-steps S env steps of each best response (default 4000000; 0 = no best responses)
  --exploit-seeds B best responses per run and side (default 2; seeds --exploit-seed .. + B - 1)
  --exploit-seed K  training seed of the first best response (default 101)
  --exploit-config FILE  config the best responses train with (default: configs/best_response.yaml,
                    the fixed attacker, so that every candidate of a sweep meets the same one)
  --exploit-sides L observer,target (default), observer or target: whose best responses to train
  --curve-episodes M  when a run's metrics.csv has no eval_* columns (trainer without periodic
                    evaluation), evaluate each of its checkpoints with M episodes per observer for
                    the training curve (scripts/repro_curve.py; default 10, 0 = off)
Binaries are taken from \$COTRAIN_BIN (default: build/bin).
EOF
}

# Bad input (and a failed step): one line on stderr, exit 2.
die() { echo "reproduce.sh: error: $*" >&2; exit 2; }
# shellcheck source=scripts/cli_common.sh
source "$ROOT/scripts/cli_common.sh"

RUNS="" STEPS="" OUT="" CONFIG="$ROOT/configs/default.yaml" EPISODES=50 JOBS="" TRAINER=auto
CROSS_EPISODES=""
EVAL_SEED=1000003 SEED_BASE=0 CURVE_EPISODES=10
EXPLOIT_STEPS=4000000 EXPLOIT_SEEDS=2 EXPLOIT_SEED=101 EXPLOIT_CONFIG="$ROOT/configs/best_response.yaml"
EXPLOIT_SIDES=observer,target
parse_options reproduce.sh '--runs RUNS' '--steps STEPS' '--out OUT' '--config CONFIG' \
  '--episodes EPISODES' '--cross-episodes CROSS_EPISODES' '--jobs JOBS' '--trainer TRAINER' \
  '--eval-seed EVAL_SEED' '--seed-base SEED_BASE' '--curve-episodes CURVE_EPISODES' \
  '--exploit-steps EXPLOIT_STEPS' '--exploit-seeds EXPLOIT_SEEDS' '--exploit-seed EXPLOIT_SEED' \
  '--exploit-config EXPLOIT_CONFIG' '--exploit-sides EXPLOIT_SIDES' -- "$@"
[[ -z "$RUNS" ]] || check_count --runs "$RUNS" 1
[[ -z "$STEPS" ]] || check_count --steps "$STEPS" 1
check_required reproduce.sh --runs "$RUNS" --steps "$STEPS" --out "$OUT"
check_count --episodes "$EPISODES" 1
CROSS_EPISODES="${CROSS_EPISODES:-$EPISODES}"
check_count --cross-episodes "$CROSS_EPISODES" 0
check_count --eval-seed "$EVAL_SEED" 0
check_count --seed-base "$SEED_BASE" 0
check_count --curve-episodes "$CURVE_EPISODES" 0
[[ -z "$JOBS" ]] || check_count --jobs "$JOBS" 1
check_exploit_option --exploit-steps "$EXPLOIT_STEPS"
check_exploit_option --exploit-seeds "$EXPLOIT_SEEDS"
check_exploit_option --exploit-seed "$EXPLOIT_SEED"
case "$TRAINER" in
  auto|service|local) ;;
  *) die "--trainer must be auto, service or local, got '$TRAINER'" ;;
esac
[[ ! -e "$OUT" || -d "$OUT" ]] || die "--out '$OUT' exists and is not a directory"
check_exploit_option --exploit-sides "$EXPLOIT_SIDES"
[[ -f "$CONFIG" ]] || die "config file '$CONFIG' not found"
if (( EXPLOIT_STEPS > 0 )); then
  check_exploit_option --exploit-config "$EXPLOIT_CONFIG"
  EXPLOIT_CONFIG="$(cd "$(dirname "$EXPLOIT_CONFIG")" && pwd)/$(basename "$EXPLOIT_CONFIG")"
fi
CONFIG="$(cd "$(dirname "$CONFIG")" && pwd)/$(basename "$CONFIG")"
[[ -x "$BIN/cotrain" ]] || die "$BIN/cotrain not found (build first: scripts/build.sh, or set COTRAIN_BIN)"
# The configs' contents (duplicate keys, values out of range), before anything is made.
check_config() {  # what file
  local err
  if ! err="$("$BIN/cotrain" config --config "$2" --print 2>&1 >/dev/null)"; then
    err="$(printf '%s\n' "$err" | grep -m1 . || true)"
    die "$1${err#*: error: }"
  fi
}
check_config "" "$CONFIG"
(( EXPLOIT_STEPS == 0 )) || check_config "--exploit-config: " "$EXPLOIT_CONFIG"

# Trainer.
case "$TRAINER" in
  auto)
    if [[ -x "$ROOT/scripts/train.sh" && -x "$BIN/cotrain-learner" && -x "$BIN/cotrain-actor" ]] &&
       "$ROOT/scripts/train.sh" --help >/dev/null 2>&1; then TRAINER=service; else TRAINER=local; fi ;;
  service)
    [[ -x "$ROOT/scripts/train.sh" ]] || die "--trainer service: scripts/train.sh not found" ;;
  local) ;;
esac
if [[ "$TRAINER" == local ]]; then
  "$BIN/cotrain" --help 2>/dev/null | grep -q '^ *train-local ' ||
    die "$BIN/cotrain has no train-local command (rebuild, or set COTRAIN_BIN)"
fi
if [[ -z "$JOBS" ]]; then
  if [[ "$TRAINER" == service ]]; then JOBS=1
  else
    threads="$(sed -n 's/^ *num_threads: *\([0-9]*\).*/\1/p' "$CONFIG" | head -1)"
    threads="${threads:-1}"; (( threads >= 1 )) || threads=1
    JOBS=$(( $(nproc) / threads )); (( JOBS >= 1 )) || JOBS=1
  fi
fi
mkdir -p "$OUT/runs"
OUT="$(cd "$OUT" && pwd)"

# Parameters of this output directory: a rerun must use the same ones.
PARAMS="runs-steps=$STEPS
config-sha256=$(sha256sum "$CONFIG" | cut -d' ' -f1)
seed-base=$SEED_BASE"
if [[ -f "$OUT/params.txt" ]]; then
  [[ "$(cat "$OUT/params.txt")" == "$PARAMS" ]] ||
    die "$OUT was made with other parameters ($(tr '\n' ' ' < "$OUT/params.txt")); use another --out"
else
  printf '%s\n' "$PARAMS" > "$OUT/params.txt"
fi

T0=$(date +%s)
elapsed() { echo "$(( $(date +%s) - T0 ))s"; }
echo "reproduce: $RUNS runs x $STEPS steps, trainer $TRAINER, $JOBS at a time, $EPISODES episodes per cell," \
     "config $CONFIG, out $OUT"

run_dir() { echo "$OUT/runs/run-$1"; }
exported() { [[ -f "$(run_dir "$1")/export/observer.pt" && -f "$(run_dir "$1")/export/target.pt" ]]; }
EVAL_NAME="eval-n$EPISODES-s$EVAL_SEED.json"

train_one() {  # runs in a subshell; output to the run's train.log
  local k="$1" dir seed
  dir="$(run_dir "$k")"; seed=$(( SEED_BASE + k ))
  mkdir -p "$dir"
  if [[ "$TRAINER" == service ]]; then
    # The service's learner resumes by itself when asked; a partial run dir is restarted.
    if [[ -d "$dir/checkpoints" ]] && ! exported "$k"; then
      rm -rf "$dir/checkpoints" "$dir/metrics.csv"
    fi
    local extra=()
    read -r -a extra <<< "${COTRAIN_TRAIN_SH_ARGS:-}"
    COTRAIN_BUILD_DIR="$(dirname "$BIN")" exec "$ROOT/scripts/train.sh" --steps "$STEPS" --seed "$seed" --run-dir "$dir" --config "$CONFIG" \
      "${extra[@]}"
  else
    local resume=()
    compgen -G "$dir/checkpoints/ckpt-*" > /dev/null && resume=(--resume)
    exec "$BIN/cotrain" train-local --config "$CONFIG" --steps "$STEPS" --seed "$seed" --run-dir "$dir" \
      "${resume[@]}"
  fi
}

# 1. Training, JOBS at a time.
todo=()
for (( k = 1; k <= RUNS; k++ )); do
  if exported "$k"; then echo "reproduce: run-$k already trained, skipped"; else todo+=("$k"); fi
done
declare -A PIDS=()
failed=0
report_progress() {
  for k in "${!PIDS[@]}"; do
    local line
    line="$(tail -n 1 "$(run_dir "$k")/train.log" 2>/dev/null | cut -c1-150)"
    echo "reproduce: [$(elapsed)] run-$k: $line"
  done
}
reap() {  # waits for one job to finish
  local k
  while true; do
    for k in "${!PIDS[@]}"; do
      if ! kill -0 "${PIDS[$k]}" 2>/dev/null; then
        if wait "${PIDS[$k]}" && exported "$k"; then
          echo "reproduce: [$(elapsed)] run-$k trained"
        else
          echo "reproduce: [$(elapsed)] run-$k FAILED, see $(run_dir "$k")/train.log:" >&2
          tail -n 5 "$(run_dir "$k")/train.log" >&2 || true
          failed=1
        fi
        unset "PIDS[$k]"
        return
      fi
    done
    sleep 2
    (( SECONDS % 30 < 2 )) && report_progress
  done
}
trap 'for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done' EXIT INT TERM
for k in "${todo[@]}"; do
  while (( ${#PIDS[@]} >= JOBS )); do reap; done
  (( failed == 0 )) || break
  mkdir -p "$(run_dir "$k")"
  echo "reproduce: [$(elapsed)] run-$k training (seed $(( SEED_BASE + k )))"
  ( train_one "$k" ) > "$(run_dir "$k")/train.log" 2>&1 &
  PIDS[$k]=$!
done
while (( ${#PIDS[@]} > 0 )); do reap; done
trap - EXIT INT TERM
(( failed == 0 )) || die "training failed; rerun the same command to resume"
T_TRAIN=$(date +%s)

# 2. Cross-play per run.
agg_args=()
for (( k = 1; k <= RUNS; k++ )); do
  dir="$(run_dir "$k")"
  ev="$dir/$EVAL_NAME"
  if [[ ! -s "$ev" ]]; then
    echo "reproduce: [$(elapsed)] run-$k cross-play, $EPISODES episodes per cell"
    "$BIN/cotrain" eval --config "$CONFIG" --format json --episodes "$EPISODES" --seed "$EVAL_SEED" \
      --observer "ts:$dir/export/observer.pt,p,random" --target "ts:$dir/export/target.pt,p,random" \
      > "$ev.tmp" || die "cotrain eval failed for run-$k"
    mv "$ev.tmp" "$ev"
  else
    echo "reproduce: run-$k cross-play already done, skipped"
  fi
  agg_args+=("run-$k=$ev")
done
# Generalisation: every run's observer (and the P-controller's) against every run's target.
if (( CROSS_EPISODES > 0 && RUNS >= 2 )); then
  observers="" targets=""
  for (( k = 1; k <= RUNS; k++ )); do
    observers+="ts:$(run_dir "$k")/export/observer.pt,"
    targets+="ts:$(run_dir "$k")/export/target.pt,"
  done
  observers+="p"
  targets+="p"
  key="runs=$RUNS episodes=$CROSS_EPISODES seed=$EVAL_SEED targets=runs+p"
  if [[ -s "$OUT/crossrun.json" && "$(cat "$OUT/crossrun.key" 2>/dev/null)" == "$key" ]]; then
    echo "reproduce: cross-run table already done, skipped"
  else
    echo "reproduce: [$(elapsed)] cross-run table: $(( RUNS + 1 )) observers x $(( RUNS + 1 )) targets," \
         "$CROSS_EPISODES episodes per cell"
    "$BIN/cotrain" eval --config "$CONFIG" --format json --episodes "$CROSS_EPISODES" \
      --seed "$EVAL_SEED" --observer "$observers" --target "$targets" > "$OUT/crossrun.json.tmp" ||
      die "cotrain eval failed for the cross-run table"
    mv "$OUT/crossrun.json.tmp" "$OUT/crossrun.json"
    printf '%s\n' "$key" > "$OUT/crossrun.key"
  fi
fi
# 3b. Best responses: per run and side, `cotrain exploit` trains EXPLOIT_SEEDS fresh opponents
# against the frozen policy; the P-controller gets the same budget once. Each exploit runs on one
# thread (the same bits as two, docs/training.md), nproc of them at a time, and evaluates with its
# own defaults (100 episodes per pairing, episode i seeded 7 + i). A directory whose
# exploit.json and exploit.key match these parameters is skipped; any other is redone.
if (( EXPLOIT_STEPS > 0 )); then
  EX_CFG="$OUT/exploit-config.yaml"
  "$PY" - "$EXPLOIT_CONFIG" "$EX_CFG" <<'EOF' || die "cannot prepare the exploit config"
import sys, yaml
src, dst = sys.argv[1:3]
with open(src) as f:
    doc = yaml.safe_load(f) or {}
doc.setdefault("train", {})["num_threads"] = 1
text = "# generated by scripts/reproduce.sh from %s\n" % src + yaml.safe_dump(doc, sort_keys=False)
try:
    with open(dst) as f:
        if f.read() == text:
            sys.exit(0)
except OSError:
    pass
with open(dst, "w") as f:
    f.write(text)
EOF
  EX_KEY="steps=$EXPLOIT_STEPS seeds=$EXPLOIT_SEEDS seed=$EXPLOIT_SEED config-sha256=$(sha256sum "$EX_CFG" | cut -d' ' -f1)"
  ex_todo=()  # "DIR|--observer|SPEC"
  add_exploit() {  # dir flag spec
    if [[ -s "$1/exploit.json" && "$(cat "$1/exploit.key" 2>/dev/null)" == "$EX_KEY" ]]; then return; fi
    ex_todo+=("$1|$2|$3")
  }
  for side in ${EXPLOIT_SIDES//,/ }; do
    add_exploit "$OUT/exploit-p-$side" "--$side" p
    for (( k = 1; k <= RUNS; k++ )); do
      add_exploit "$(run_dir "$k")/exploit-$side" "--$side" "ts:$(run_dir "$k")/export/$side.pt"
    done
  done
  EX_JOBS=$(nproc)
  echo "reproduce: [$(elapsed)] best responses: ${#ex_todo[@]} exploit runs to do ($EXPLOIT_SEEDS x" \
       "$EXPLOIT_STEPS steps each, sides $EXPLOIT_SIDES, $EX_JOBS at a time, config $EXPLOIT_CONFIG)"
  exploit_one() {  # dir flag spec; output to dir.log
    local dir="$1"
    rm -rf "$dir"
    "$BIN/cotrain" exploit "$2" "$3" --steps "$EXPLOIT_STEPS" --seeds "$EXPLOIT_SEEDS" \
      --seed "$EXPLOIT_SEED" --config "$EX_CFG" --out "$dir" > "$dir.log" 2>&1 || return 1
    printf '%s\n' "$EX_KEY" > "$dir/exploit.key"
  }
  declare -A EXP=()
  ex_failed=0
  ex_reap() {  # waits for one exploit run to finish
    local i item
    while true; do
      for i in "${!EXP[@]}"; do
        if ! kill -0 "${EXP[$i]}" 2>/dev/null; then
          item="${ex_todo[$i]}"
          if wait "${EXP[$i]}"; then
            echo "reproduce: [$(elapsed)] best responses done: ${item%%|*}"
          else
            echo "reproduce: [$(elapsed)] best responses FAILED: ${item%%|*}, see ${item%%|*}.log:" >&2
            tail -n 5 "${item%%|*}.log" >&2 || true
            ex_failed=1
          fi
          unset "EXP[$i]"
          return
        fi
      done
      sleep 1
    done
  }
  trap 'for p in "${EXP[@]}"; do kill "$p" 2>/dev/null || true; done' EXIT INT TERM
  for i in "${!ex_todo[@]}"; do
    while (( ${#EXP[@]} >= EX_JOBS )); do ex_reap; done
    (( ex_failed == 0 )) || break
    IFS='|' read -r dir flag spec <<< "${ex_todo[$i]}"
    mkdir -p "$(dirname "$dir")"
    ( exploit_one "$dir" "$flag" "$spec" ) &
    EXP[$i]=$!
  done
  while (( ${#EXP[@]} > 0 )); do ex_reap; done
  trap - EXIT INT TERM
  (( ex_failed == 0 )) || die "best responses failed; rerun the same command to resume"
fi
# Training curve of the baselines against the co-trained target: from the eval_* columns of
# metrics.csv (PeriodicEvaluator), else post-hoc from the run's checkpoints.
if (( CURVE_EPISODES > 0 )); then
  curve_pids=()
  for (( k = 1; k <= RUNS; k++ )); do
    dir="$(run_dir "$k")"
    if head -n 1 "$dir/metrics.csv" 2>/dev/null | grep -q eval_cotrained_return; then continue; fi
    while (( $(jobs -rp | wc -l) >= JOBS )); do sleep 1; done
    echo "reproduce: [$(elapsed)] run-$k training curve from its checkpoints ($CURVE_EPISODES episodes per observer)"
    "$PY" "$ROOT/scripts/repro_curve.py" --run "$dir" --bin "$BIN" --config "$CONFIG" \
      --episodes "$CURVE_EPISODES" --seed "$EVAL_SEED" > "$dir/curve.log" 2>&1 &
    curve_pids+=("$!")
  done
  for p in "${curve_pids[@]}"; do wait "$p" || curve_failed=1; done
  if [[ -n "${curve_failed:-}" ]]; then
    cat "$OUT"/runs/run-*/curve.log >&2 2>/dev/null || true
    die "repro_curve failed (see OUT/runs/run-*/curve.log)"
  fi
fi
T_EVAL=$(date +%s)

# 4. Tables, sweep table, median run, figures.
"$PY" "$ROOT/scripts/repro_aggregate.py" --out "$OUT" "${agg_args[@]}" || die "aggregation failed"
"$PY" "$ROOT/scripts/sweep_table.py" "$OUT" > /dev/null || die "sweep_table failed"
MEDIAN="$("$PY" -c 'import json,sys; print(json.load(open(sys.argv[1]))["median_run"])' "$OUT/results.json")"
mdir="$OUT/runs/$MEDIAN"
echo "reproduce: median-return run $MEDIAN; rollout of its first evaluation episode"
"$BIN/cotrain" rollout --config "$CONFIG" --observer "ts:$mdir/export/observer.pt" \
  --target "ts:$mdir/export/target.pt" --episodes 1 --seed "$EVAL_SEED" \
  --trace "$OUT/median_trace.csv" || die "cotrain rollout failed"
metrics=()
for (( k = 1; k <= RUNS; k++ )); do
  [[ -s "$(run_dir "$k")/metrics.csv" ]] && metrics+=("$(run_dir "$k")/metrics.csv")
done
(( ${#metrics[@]} > 0 )) || die "no metrics.csv in any run"
FOV="$(sed -n 's/^ *fov: *\([0-9.eE+-]*\).*/\1/p' "$CONFIG" | head -1)"
"$PY" "$ROOT/scripts/plot_training_curve.py" --out "$OUT/training_curve.png" "${metrics[@]}" ||
  die "plot_training_curve failed"
"$PY" "$ROOT/scripts/plot_episode.py" --trace "$OUT/median_trace.csv" --out "$OUT/episode.png" \
  --fov "${FOV:-1.4}" --title "median run $MEDIAN, co-trained vs co-trained" || die "plot_episode failed"
"$PY" "$ROOT/scripts/plot_crossplay.py" --results "$OUT/results.json" --out "$OUT/crossplay.png" ||
  die "plot_crossplay failed"
T_END=$(date +%s)
cat > "$OUT/timing.txt" <<EOF
training_s=$(( T_TRAIN - T0 ))
crossplay_and_curves_s=$(( T_EVAL - T_TRAIN ))
tables_figures_s=$(( T_END - T_EVAL ))
total_s=$(( T_END - T0 ))
EOF
echo "reproduce: done in $(elapsed) (this invocation: training $(( T_TRAIN - T0 ))s, cross-play + curves" \
     "$(( T_EVAL - T_TRAIN ))s, tables+figures $(( T_END - T_EVAL ))s)"
cat "$OUT/table1.md"
cat "$OUT/summary.md"
echo "reproduce: wrote $OUT/{table1.md,table2.md,table3.md,results.json,summary.md,training_curve.png,episode.png,crossplay.png}"
