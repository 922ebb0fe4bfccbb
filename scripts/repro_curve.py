#!/usr/bin/python3
"""Post-hoc evaluation curve of one training run from its checkpoints, for runs whose
metrics.csv has no eval_* columns (the trainer ran without PeriodicEvaluator): every complete
checkpoint RUN/checkpoints/ckpt-N is played with `cotrain eval` as observers {ckpt, p, random}
against the ckpt target, deterministic, fixed seeds (the same numbers PeriodicEvaluator would have
written at iteration N with the same episodes and seed). Writes RUN/eval_curve.csv with columns
iteration, env_steps, eval_cotrained_return, eval_cotrained_ospa, eval_p_return, eval_p_ospa,
eval_random_return, eval_random_ospa. Per-checkpoint results are cached in RUN/eval_curve/.

Usage: repro_curve.py --run RUN_DIR --bin BIN_DIR [--config FILE] [--episodes 10] [--seed 1000003]
"""
import csv
import json
import os
import subprocess
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

COLS = ["eval_cotrained_return", "eval_cotrained_ospa", "eval_p_return", "eval_p_ospa",
        "eval_random_return", "eval_random_ospa"]


def steps_by_iteration(metrics):
    out = {}
    if os.path.isfile(metrics):
        with open(metrics, newline="") as f:
            for r in csv.DictReader(f):
                try:
                    out[int(r["iteration"])] = int(float(r["env_steps"]))
                except (KeyError, ValueError):
                    pass
    return out


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", required=True)
    ap.add_argument("--bin", required=True)
    ap.add_argument("--config", default=None)
    ap.add_argument("--episodes", type=cli_common.positive_int, default=10)
    ap.add_argument("--seed", type=cli_common.count, default=1000003)
    a = ap.parse_args(argv)
    ck_root = os.path.join(a.run, "checkpoints")
    if not os.path.isdir(ck_root):
        print("repro_curve.py: error: %s has no checkpoints/" % a.run, file=sys.stderr)
        return 1
    cache = os.path.join(a.run, "eval_curve")
    os.makedirs(cache, exist_ok=True)
    steps = steps_by_iteration(os.path.join(a.run, "metrics.csv"))
    rows = []
    for name in sorted(os.listdir(ck_root)):
        d = os.path.join(ck_root, name)
        if not name.startswith("ckpt-") or not os.path.isfile(os.path.join(d, "COMPLETE")):
            continue
        it = int(name[len("ckpt-"):])
        cached = os.path.join(cache, "%s-n%d-s%d.json" % (name, a.episodes, a.seed))
        if not os.path.isfile(cached):
            cmd = [os.path.join(a.bin, "cotrain"), "eval", "--format", "json", "--episodes",
                   str(a.episodes), "--seed", str(a.seed), "--observer",
                   "ckpt:%s,p,random" % d, "--target", "ckpt:%s" % d]
            if a.config:
                cmd += ["--config", a.config]
            p = subprocess.run(cmd, capture_output=True, text=True)
            if p.returncode != 0:
                print("repro_curve.py: error: %s failed: %s" % (" ".join(cmd), p.stderr.strip()), file=sys.stderr)
                return 1
            with open(cached + ".tmp", "w") as f:
                f.write(p.stdout)
            os.replace(cached + ".tmp", cached)
        with open(cached) as f:
            cells = json.load(f)["cells"]
        by_obs = {}
        for c in cells:
            role = c["observer"] if c["observer"] in ("p", "random") else "cotrained"
            by_obs[role] = c
        vals = []
        for role in ("cotrained", "p", "random"):
            vals += [by_obs[role]["return_mean"], by_obs[role]["ospa_mean"]]
        rows.append([it, steps.get(it, "nan")] + vals)
    rows.sort(key=lambda r: r[0])
    with open(os.path.join(a.run, "eval_curve.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "env_steps"] + COLS)
        w.writerows(rows)
    print("repro_curve.py: %s: %d checkpoints evaluated (%d episodes per cell)" % (a.run, len(rows),
                                                                               a.episodes))
    return 0


if __name__ == "__main__":
    cli_common.run(main)
