#!/usr/bin/python3
"""Training curve (the paper's learning-curve figure) from the runs' metrics.csv files.

Each run's observer return (the training window mean, column observer_return) is a thin line against
env steps, the mean over runs bold with its mu +- 2 sigma band; when the eval_* columns of periodic
evaluation are present (PeriodicEvaluator), the P-controller and random observers against the
co-trained target are drawn as their mean over runs with 2-sigma bands, and the deterministic
co-trained observer as a dashed line. Without eval_* columns, a sibling eval_curve.csv
(scripts/repro_curve.py: post-hoc evaluation of the run's checkpoints) is used. Runs are linearly interpolated onto a common step grid (the
range every run covers).

Usage: plot_training_curve.py --out FILE.png METRICS.csv [METRICS.csv ...]
"""
import csv
import math
import os
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)
import warnings

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def read_metrics(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError("%s: no rows" % path)
    if "env_steps" not in rows[0]:
        raise ValueError("%s: needs the column env_steps" % path)
    cols = {}
    for k in rows[0].keys():
        vals = []
        for r in rows:
            try:
                vals.append(float(r[k]) if r[k] not in ("", None) else math.nan)
            except ValueError:
                vals.append(math.nan)
        cols[k] = np.array(vals)
    # A resumed run repeats the iterations after its last checkpoint: keep the last of each.
    steps = cols["env_steps"]
    keep = np.array([i for i in range(len(steps)) if i == len(steps) - 1 or steps[i] < steps[i + 1:].min()])
    return {k: v[keep] for k, v in cols.items()}


def eval_series(path, metrics):
    """{column: (steps, values)} of the eval_* columns: from metrics.csv itself, else from a sibling
    eval_curve.csv (scripts/repro_curve.py, post-hoc evaluation of checkpoints)."""
    src = metrics
    if not any(c.startswith("eval_") and not np.all(np.isnan(v)) for c, v in metrics.items()):
        side = os.path.join(os.path.dirname(os.path.abspath(path)), "eval_curve.csv")
        if not os.path.isfile(side):
            return {}
        try:
            src = read_metrics(side)
        except ValueError:
            return {}
    return {c: (src["env_steps"], v) for c, v in src.items() if c.startswith("eval_")}


def on_grid(x, y, grid):
    ok = ~np.isnan(y)
    if ok.sum() == 0:
        return None
    if ok.sum() == 1:
        return np.full_like(grid, y[ok][0], dtype=float)
    out = np.interp(grid, x[ok], y[ok])
    # No extrapolation: a series that starts later (e.g. the first checkpoint) is blank before.
    out[(grid < x[ok].min() - 1e-9) | (grid > x[ok].max() + 1e-9)] = np.nan
    return out


def band(ax, grid, curves, color, label, lw=2.2):
    arr = np.array(curves)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mu = np.nanmean(arr, axis=0)
        s2 = 2.0 * np.nanstd(arr, axis=0)
    ax.plot(grid, mu, color=color, lw=lw, label=label)
    ax.fill_between(grid, mu - s2, mu + s2, color=color, alpha=0.18, lw=0)


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--points", type=cli_common.positive_int, default=200, help="grid points")
    ap.add_argument("--title", default="Observer learning curves")
    ap.add_argument("metrics", nargs="+")
    a = ap.parse_args(argv)
    try:
        runs = [read_metrics(p) for p in a.metrics]
        for r in runs:
            if "observer_return" not in r:
                raise ValueError("a metrics file lacks observer_return")
        evals = [eval_series(p, r) for p, r in zip(a.metrics, runs)]
    except (OSError, ValueError) as e:
        print("plot_training_curve.py: error: %s" % e, file=sys.stderr)
        return 1
    lo = max(r["env_steps"][0] for r in runs)
    hi = min(r["env_steps"][-1] for r in runs)
    if hi <= lo:
        hi = lo + 1
    grid = np.linspace(lo, hi, a.points)
    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    train = []
    for r in runs:
        y = on_grid(r["env_steps"], r["observer_return"], grid)
        if y is None:
            continue
        train.append(y)
        ax.plot(grid, y, color="tab:blue", lw=0.6, alpha=0.35)
    if train:
        band(ax, grid, train, "tab:blue", "co-trained observer (training episodes, %d runs)" % len(train))
    for col, color, label, ls in (
            ("eval_cotrained_return", "navy", "co-trained observer, deterministic eval", "--"),
            ("eval_p_return", "tab:green", "P-controller observer vs co-trained target", "-"),
            ("eval_random_return", "gold", "random observer vs co-trained target", "-")):
        curves = []
        for ev in evals:
            if col in ev:
                y = on_grid(ev[col][0], ev[col][1], grid)
                if y is not None:
                    curves.append(y)
        if not curves:
            continue
        if ls == "--":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                m = np.nanmean(np.array(curves), axis=0)
            ax.plot(grid, m, color=color, lw=1.4, ls="--", label=label)
        else:
            band(ax, grid, curves, color, label, lw=1.8)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("observer episode return")
    ax.set_title(a.title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(a.out)
    print("plot_training_curve.py: wrote %s (%d runs, steps %.0f..%.0f)" % (a.out, len(runs), lo, hi))
    return 0


if __name__ == "__main__":
    cli_common.run(main)
