#!/usr/bin/env bash
# Compares training configs over many seeds: for each config, scripts/reproduce.sh trains R runs
# (seeds first-seed .. first-seed + R - 1), plays each run's cross-play matrix and the cross-run
# table, trains best responses against each run's observer and target (exploitability), and
# scripts/sweep_table.py writes one table per config and a comparison ranked by the observer's
# worst case (OUT/summary.md).
# Resumable: rerun the same command and finished runs and evaluations are skipped, interrupted
# runs resume from their latest checkpoint.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${COTRAIN_BIN:-$ROOT/build/bin}"
PY=/usr/bin/python3

usage() {
  cat <<EOF
Usage: scripts/sweep.sh --configs A.yaml[,B.yaml...] --seeds R --steps S --out DIR [options]
  --configs LIST      comma-separated config files; each config's name is its file name without
                      .yaml (names must differ)
  --seeds R           training runs per config (required)
  --steps S           env steps per run (required)
  --out DIR           output directory: DIR/<name>/ per config, DIR/summary.md (required)
  --first-seed K      seeds K .. K + R - 1 (default 1)
  --trainer T         local (default: cotrain train-local, in process, deterministic) or service
                      (scripts/train.sh: cotrain-learner + cotrain-actor)
  --jobs J            training runs at a time (default: the number of cores with --trainer local,
                      each run on one thread, which trains exactly what train.num_threads: 2 would;
                      1 with --trainer service)
  --episodes N        episodes per cell of each run's 3 x 3 matrix (default 100)
  --cross-episodes N  episodes per cell of the cross-run table (default 50)
  --eval-seed K       base seed of the evaluation episodes (default 1000003)
  --exploit-steps S   env steps of each best response (default 4000000; 0 = none)
  --exploit-seeds B   best responses per run and side (default 2)
  --exploit-seed K    training seed of the first best response (default 101)
  --exploit-config F  config the best responses of every candidate train with (default
                      configs/best_response.yaml: the same fixed attacker for every candidate)
  --exploit-sides L   observer,target (default), observer or target
  --k8s-job FILE      train nothing here: write FILE, a Kubernetes Indexed Job with one training
                      run per index (and a ConfigMap of the configs), results to a volume in this
                      layout; then rerun the same command without --k8s-job, --out on that volume,
                      to evaluate and write the tables (docs/cluster.md, "Sweeps on a cluster")
  --k8s-name NAME     the Job's name (default cotrain-sweep)
  --k8s-claim PVC     the PersistentVolumeClaim mounted at /results (default cotrain-sweep-results)
  --k8s-namespace NS  (default cotrain)
  --k8s-parallelism P pods at a time (default 16, at most the number of runs)
Binaries are taken from \$COTRAIN_BIN (default: build/bin).
EOF
}
# Bad input (and a failed step): one line on stderr, exit 2.
die() { echo "sweep.sh: error: $*" >&2; exit 2; }
# shellcheck source=scripts/cli_common.sh
source "$ROOT/scripts/cli_common.sh"

CONFIGS="" SEEDS="" STEPS="" OUT="" FIRST_SEED=1 TRAINER=local JOBS="" EPISODES=100
CROSS_EPISODES=50 EVAL_SEED=1000003
EXPLOIT_ARGS=()
K8S_JOB="" K8S_NAME=cotrain-sweep K8S_CLAIM=cotrain-sweep-results K8S_NS=cotrain K8S_PAR=16
parse_options sweep.sh '--configs CONFIGS' '--seeds SEEDS' '--steps STEPS' '--out OUT' \
  '--first-seed FIRST_SEED' '--trainer TRAINER' '--jobs JOBS' '--episodes EPISODES' \
  '--cross-episodes CROSS_EPISODES' '--eval-seed EVAL_SEED' '--exploit-steps @EXPLOIT_ARGS' \
  '--exploit-seeds @EXPLOIT_ARGS' '--exploit-seed @EXPLOIT_ARGS' '--exploit-config @EXPLOIT_ARGS' \
  '--exploit-sides @EXPLOIT_ARGS' '--k8s-job K8S_JOB' '--k8s-name K8S_NAME' \
  '--k8s-claim K8S_CLAIM' '--k8s-namespace K8S_NS' '--k8s-parallelism K8S_PAR' -- "$@"
[[ -z "$SEEDS" ]] || check_count --seeds "$SEEDS" 1
[[ -z "$STEPS" ]] || check_count --steps "$STEPS" 1
check_required sweep.sh --configs "$CONFIGS" --seeds "$SEEDS" --steps "$STEPS" --out "$OUT"
check_count --first-seed "$FIRST_SEED" 1
check_count --episodes "$EPISODES" 1
check_count --cross-episodes "$CROSS_EPISODES" 0
check_count --eval-seed "$EVAL_SEED" 0
case "$TRAINER" in local|service) ;; *) die "--trainer must be local or service, got '$TRAINER'" ;; esac
# The best-response options go to scripts/reproduce.sh per config: checked here, before the first
# config trains.
for (( i = 0; i < ${#EXPLOIT_ARGS[@]}; i += 2 )); do
  check_exploit_option "${EXPLOIT_ARGS[$i]}" "${EXPLOIT_ARGS[$((i + 1))]}"
done
[[ ! -e "$OUT" || -d "$OUT" ]] || die "--out '$OUT' exists and is not a directory"
if [[ -n "$K8S_JOB" ]]; then
  [[ "$TRAINER" == local ]] || die "--k8s-job runs cotrain train-local in each pod: drop --trainer $TRAINER"
  check_count --k8s-parallelism "$K8S_PAR" 1
  dns='^[a-z0-9]([-a-z0-9]*[a-z0-9])?$'
  [[ "$K8S_NAME" =~ $dns && ${#K8S_NAME} -le 52 ]] ||
    die "--k8s-name must be a DNS label of at most 52 characters (lower case, digits, '-'), got '$K8S_NAME'"
  [[ "$K8S_NS" =~ $dns ]] || die "--k8s-namespace must be a DNS label, got '$K8S_NS'"
  [[ "$K8S_CLAIM" =~ ^[a-z0-9]([-.a-z0-9]*[a-z0-9])?$ ]] || die "--k8s-claim must be a DNS name, got '$K8S_CLAIM'"
fi
if [[ -z "$JOBS" ]]; then
  if [[ "$TRAINER" == local ]]; then JOBS=$(nproc); else JOBS=1; fi
fi
check_count --jobs "$JOBS" 1
[[ -x "$BIN/cotrain" ]] || die "$BIN/cotrain not found (build first: scripts/build.sh, or set COTRAIN_BIN)"

IFS=',' read -r -a FILES <<< "$CONFIGS"
declare -A SEEN=()
NAMES=()
for f in "${FILES[@]}"; do
  [[ -f "$f" ]] || die "config file '$f' not found"
  name="$(basename "$f")"; name="${name%.yaml}"; name="${name%.yml}"
  [[ -z "${SEEN[$name]:-}" ]] || die "two configs are named '$name'; rename one"
  SEEN[$name]="$f"
  NAMES+=("$name")
  # Validate now, not after the first configs have trained for an hour.
  if ! err="$("$BIN/cotrain" eval --config "$f" --observer p --target p --episodes 1 2>&1 >/dev/null)"; then
    err="$(printf '%s\n' "$err" | grep -m1 . || true)"
    die "config '$f' does not load: ${err#*: error: }"
  fi
done
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"

# Per config: a copy with the run's thread count. With the local trainer each run takes one
# thread: the two agents' updates then run one after the other instead of side by side, which
# changes nothing in what is computed (each agent's update is single-threaded either way).
prepare_config() {  # name source_file -> prints the file to train with
  local name="$1" src="$2" dst="$OUT/$1/config.yaml"
  mkdir -p "$OUT/$name"
  "$PY" - "$src" "$dst" "$TRAINER" <<'EOF'
import sys, yaml
src, dst, trainer = sys.argv[1:4]
with open(src) as f:
    doc = yaml.safe_load(f) or {}
if trainer == "local":
    doc.setdefault("train", {})["num_threads"] = 1
text = "# generated by scripts/sweep.sh from %s\n" % src + yaml.safe_dump(doc, sort_keys=False)
try:
    with open(dst) as f:
        if f.read() == text:
            sys.exit(0)  # unchanged: keep the file (reproduce.sh checks its hash)
except OSError:
    pass
with open(dst, "w") as f:
    f.write(text)
EOF
  echo "$dst"
}

if [[ -n "$K8S_JOB" ]]; then
  specs=()
  for name in "${NAMES[@]}"; do
    [[ "$name" =~ ^[A-Za-z0-9_.-]+$ ]] || die "config name '$name' is not a valid ConfigMap key"
    specs+=("$name=$(prepare_config "$name" "${SEEN[$name]}")")
  done
  "$PY" "$ROOT/scripts/sweep_k8s.py" --out "$K8S_JOB" --seeds "$SEEDS" --steps "$STEPS" \
    --first-seed "$FIRST_SEED" --name "$K8S_NAME" --claim "$K8S_CLAIM" --namespace "$K8S_NS" \
    --parallelism "$K8S_PAR" "${specs[@]}" || die "could not write $K8S_JOB"
  echo "sweep: after the Job completes, mount $K8S_CLAIM here as --out and rerun this command" \
       "without --k8s-job: trained runs are skipped, the evaluations and tables are made"
  exit 0
fi

T0=$(date +%s)
echo "sweep: ${#NAMES[@]} configs x $SEEDS seeds x $STEPS steps, trainer $TRAINER, $JOBS runs at a time," \
     "out $OUT"
dirs=()
for name in "${NAMES[@]}"; do
  cfg="$(prepare_config "$name" "${SEEN[$name]}")"
  echo "sweep: [$(( $(date +%s) - T0 ))s] config $name (${SEEN[$name]})"
  "$ROOT/scripts/reproduce.sh" --runs "$SEEDS" --steps "$STEPS" --out "$OUT/$name" --config "$cfg" \
    --trainer "$TRAINER" --jobs "$JOBS" --episodes "$EPISODES" --cross-episodes "$CROSS_EPISODES" \
    --eval-seed "$EVAL_SEED" --seed-base $(( FIRST_SEED - 1 )) --curve-episodes 0 "${EXPLOIT_ARGS[@]}" \
    > "$OUT/$name/reproduce.log" 2>&1 ||
    { tail -n 20 "$OUT/$name/reproduce.log" >&2; die "config $name failed (log: $OUT/$name/reproduce.log); rerun to resume"; }
  dirs+=("$OUT/$name")
done
"$PY" "$ROOT/scripts/sweep_table.py" --compare "$OUT" "${dirs[@]}" > /dev/null || die "sweep_table failed"
echo "sweep: done in $(( $(date +%s) - T0 ))s"
cat "$OUT/summary.md"
