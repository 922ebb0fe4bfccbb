#!/usr/bin/python3
"""Writes a sweep as a Kubernetes Indexed Job (called by scripts/sweep.sh --k8s-job).

    sweep_k8s.py --out FILE --seeds R --steps S --first-seed K --name NAME --claim PVC
                 --namespace NS --parallelism P CONFIG_NAME=CONFIG_FILE ...

One document per object: a ConfigMap with every config (key <config name>.yaml) and a Job with
completionMode Indexed and R x (number of configs) completions. Index i trains config i // R with
seed K + i % R into <results>/<config name>/runs/run-<i % R + 1>/, the layout scripts/sweep.sh and
scripts/reproduce.sh use, so that `scripts/sweep.sh` with the same arguments and --out on the
results volume skips the trained runs and writes the tables. A pod that is restarted resumes its
run from the newest checkpoint; a run already exported is not trained again.
"""

import yaml

import cli_common  # scripts/: one-line errors, exit 2

# The pod's script. COTRAIN_RESULTS / COTRAIN_CONFIGS are set in the container's env; the checks
# (scripts/check_manifests.py --sweep-job) run it with their own directories and a stub cotrain.
POD_SCRIPT = r"""set -euo pipefail
read -r -a names <<< "$COTRAIN_SWEEP_CONFIGS"
i=$JOB_COMPLETION_INDEX
c=$(( i / COTRAIN_SWEEP_SEEDS )); k=$(( i % COTRAIN_SWEEP_SEEDS + 1 ))
(( c < ${#names[@]} )) || { echo "sweep: index $i is beyond the sweep" >&2; exit 2; }
name=${names[$c]}
seed=$(( COTRAIN_SWEEP_FIRST_SEED - 1 + k ))
dir=$COTRAIN_RESULTS/$name/runs/run-$k
mkdir -p "$dir"
if [[ -f $dir/export/observer.pt && -f $dir/export/target.pt ]]; then
  echo "sweep: $name run-$k (seed $seed) already trained"; exit 0
fi
resume=()
compgen -G "$dir/checkpoints/ckpt-*" > /dev/null && resume=(--resume)
echo "sweep: $name run-$k, seed $seed, $COTRAIN_SWEEP_STEPS steps, into $dir ${resume[*]}"
cotrain train-local --config "$COTRAIN_CONFIGS/$name.yaml" --steps "$COTRAIN_SWEEP_STEPS" \
  --seed "$seed" --run-dir "$dir" "${resume[@]}" 2>&1 | tee -a "$dir/train.log"
"""


class _Dumper(yaml.SafeDumper):
    """Multi-line strings (the configs, the pod's script) as literal blocks, readable in review."""


_Dumper.add_representer(
    str, lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s, style="|" if "\n" in s else None))


def main() -> int:
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--seeds", type=cli_common.positive_int, required=True)
    ap.add_argument("--steps", type=cli_common.positive_int, required=True)
    ap.add_argument("--first-seed", type=cli_common.positive_int, required=True)
    ap.add_argument("--name", required=True)
    ap.add_argument("--claim", required=True)
    ap.add_argument("--namespace", required=True)
    ap.add_argument("--parallelism", type=cli_common.positive_int, required=True)
    ap.add_argument("configs", nargs="+", help="NAME=FILE")
    a = ap.parse_args()
    names, data = [], {}
    for spec in a.configs:
        name, _, path = spec.partition("=")
        with open(path, encoding="utf-8") as f:
            data[name + ".yaml"] = f.read()
        names.append(name)
    total = a.seeds * len(names)
    labels = {"app.kubernetes.io/name": "cotrain-sweep", "cotrain/sweep": a.name}
    configmap = {
        "apiVersion": "v1", "kind": "ConfigMap",
        "metadata": {"name": a.name + "-configs", "namespace": a.namespace, "labels": dict(labels)},
        "data": data,
    }
    env = {
        "COTRAIN_SWEEP_CONFIGS": " ".join(names),
        "COTRAIN_SWEEP_SEEDS": str(a.seeds),
        "COTRAIN_SWEEP_FIRST_SEED": str(a.first_seed),
        "COTRAIN_SWEEP_STEPS": str(a.steps),
        "COTRAIN_RESULTS": "/results",
        "COTRAIN_CONFIGS": "/configs",
    }
    job = {
        "apiVersion": "batch/v1", "kind": "Job",
        "metadata": {
            "name": a.name, "namespace": a.namespace, "labels": dict(labels),
            "annotations": {
                "cotrain/sweep-configs": ",".join(names),
                "cotrain/sweep-seeds": str(a.seeds),
                "cotrain/sweep-first-seed": str(a.first_seed),
                "cotrain/sweep-steps": str(a.steps),
            },
        },
        "spec": {
            "completionMode": "Indexed",
            "completions": total,
            "parallelism": max(1, min(a.parallelism, total)),
            # Each index may fail (a node lost) and restart a few times; it resumes its run.
            "backoffLimit": 3 * total,
            "template": {
                "metadata": {"labels": dict(labels)},
                "spec": {
                    "restartPolicy": "OnFailure",
                    "automountServiceAccountToken": False,
                    "securityContext": {"runAsNonRoot": True, "runAsUser": 10001,
                                        "runAsGroup": 10001, "fsGroup": 10001,
                                        "seccompProfile": {"type": "RuntimeDefault"}},
                    "containers": [{
                        "name": "train",
                        "image": "cotrain",
                        "imagePullPolicy": "IfNotPresent",
                        "command": ["/bin/bash", "-c", POD_SCRIPT],
                        "env": [{"name": k, "value": v} for k, v in env.items()],
                        # One training run: one thread (train.num_threads 1 in the sweep's
                        # config copies), one core.
                        "resources": {"requests": {"cpu": "1", "memory": "1Gi"},
                                      "limits": {"cpu": "1", "memory": "2Gi"}},
                        "securityContext": {"allowPrivilegeEscalation": False,
                                            "readOnlyRootFilesystem": True,
                                            "capabilities": {"drop": ["ALL"]}},
                        "volumeMounts": [
                            {"name": "results", "mountPath": "/results"},
                            {"name": "configs", "mountPath": "/configs", "readOnly": True},
                            {"name": "tmp", "mountPath": "/tmp"},
                        ],
                    }],
                    "volumes": [
                        {"name": "results", "persistentVolumeClaim": {"claimName": a.claim}},
                        {"name": "configs", "configMap": {"name": a.name + "-configs"}},
                        {"name": "tmp", "emptyDir": {"sizeLimit": "256Mi"}},
                    ],
                },
            },
        },
    }
    header = (f"# A cotrain sweep as a Kubernetes Indexed Job, written by scripts/sweep.sh: "
              f"{len(names)} config(s) x {a.seeds} seeds x {a.steps} steps.\n"
              f"# kubectl apply -f {a.out}; the PersistentVolumeClaim {a.claim} (namespace "
              f"{a.namespace}) must exist.\n"
              "# Then mount that volume as the sweep's --out and rerun the same sweep.sh command "
              "without --k8s-job: it skips the trained runs and writes the tables.\n")
    with open(a.out, "w", encoding="utf-8") as f:
        f.write(header)
        yaml.dump_all([configmap, job], f, Dumper=_Dumper, sort_keys=False, width=100)
    print(f"sweep: wrote {a.out}: ConfigMap {a.name}-configs and Indexed Job {a.name} "
          f"({total} completions, {job['spec']['parallelism']} at a time)")
    return 0


if __name__ == "__main__":
    cli_common.run(main)
