#!/usr/bin/python3
"""Are two sets of runs of the same length equally good? The co-trained observer's return per run
against each target (co-trained partner, P, random), from two reproductions' results.json
(scripts/repro_aggregate.py, as scripts/sweep.sh writes them per config), as a Markdown table:
mean, standard deviation and runs of each set, the difference of the means (B - A), and a
two-sided permutation test of that difference.

Usage: sweep_compare.py A/results.json B/results.json [--labels A,B] [--resamples 20000] [--seed 1]
"""
import json
import math
import random
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

TARGETS = [("cotrained", "own target"), ("p", "P target"), ("random", "random target")]


def returns(results, target):
    """The co-trained observer's mean return of each run against `target` (key 'target|observer')."""
    out = []
    for run in sorted(results["per_run"]):
        cell = results["per_run"][run].get("%s|cotrained" % target)
        if cell is None:
            raise ValueError("run %s has no cell %s|cotrained" % (run, target))
        out.append(float(cell["return_mean"]))
    return out


def mean_sd(xs):
    m = sum(xs) / len(xs)
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
    return m, sd


def permutation_p(a, b, resamples, seed):
    """Two-sided: the share of relabellings whose |mean difference| is at least the observed one
    (the observed labelling counted, so p > 0)."""
    rng = random.Random(seed)
    observed = abs(sum(b) / len(b) - sum(a) / len(a))
    pooled = list(a) + list(b)
    hits = 1
    for _ in range(resamples):
        rng.shuffle(pooled)
        pa, pb = pooled[:len(a)], pooled[len(a):]
        if abs(sum(pb) / len(pb) - sum(pa) / len(pa)) >= observed - 1e-12:
            hits += 1
    return hits / (resamples + 1)


def table(res_a, res_b, labels, resamples, seed):
    la, lb = labels
    lines = ["| co-trained observer vs | %s (mean, sd, n) | %s (mean, sd, n) | difference | "
             "permutation p (two-sided, %d) |" % (la, lb, resamples),
             "|---|---|---|---|---|"]
    for key, name in TARGETS:
        a, b = returns(res_a, key), returns(res_b, key)
        (ma, sa), (mb, sb) = mean_sd(a), mean_sd(b)
        p = permutation_p(a, b, resamples, seed)
        lines.append("| %s | %.1f, %.1f, %d | %.1f, %.1f, %d | %+.1f | %.2f |"
                     % (name, ma, sa, len(a), mb, sb, len(b), mb - ma, p))
    return "\n".join(lines)


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--labels", default="A,B")
    ap.add_argument("--resamples", type=cli_common.positive_int, default=20000)
    ap.add_argument("--seed", type=cli_common.count, default=1)
    args = ap.parse_args(argv)
    labels = args.labels.split(",")
    if len(labels) != 2:
        print("sweep_compare.py: error: --labels needs two names separated by a comma", file=sys.stderr)
        return 2
    if args.resamples < 1:
        print("sweep_compare.py: error: --resamples must be at least 1", file=sys.stderr)
        return 2
    try:
        with open(args.a) as f:
            res_a = json.load(f)
        with open(args.b) as f:
            res_b = json.load(f)
        print(table(res_a, res_b, labels, args.resamples, args.seed))
    except (OSError, ValueError, KeyError) as e:
        print("sweep_compare.py: error: %s" % e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    cli_common.run(main)
