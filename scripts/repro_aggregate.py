#!/usr/bin/python3
"""Aggregates per-run cross-play matrices into the paper's Tables 1-3 (docs/model.md, section 11).

Input: one `cotrain eval --format json` file per training run, each holding the 3 x 3 matrix of
observers {co-trained, p, random} against targets {co-trained, p, random} (a spec starting with
"ts:" or "ckpt:" is that run's co-trained policy).

  Table 1: mean observer return: mean over runs of the per-run means, 2 sigma over runs.
  Table 2: 2 sigma over episodes of each run's cell, and its mean over runs.
  Table 3: mean OSPA (c = 500 m): mean over runs of the per-run means, 2 sigma over runs.
  sigma is the population standard deviation (ddof = 0), as cotrain's Summarize().
  Median run: the run whose co-trained vs co-trained mean return is the median over runs; for an even
  number of runs the lower median (sorted ascending, index (R - 1) // 2); ties by run order.

Usage: repro_aggregate.py --out DIR RUN_NAME=EVAL.json [RUN_NAME=EVAL.json ...]
Writes DIR/table1.md, DIR/table2.md, DIR/table3.md and DIR/results.json.
"""
import json
import math
import os
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

ROLES = ["cotrained", "p", "random"]
LABELS = {"cotrained": "Co-Training", "p": "P-controller", "random": "Random"}


def role_of(spec):
    if spec in ("p", "random"):
        return spec
    if spec.startswith("ts:") or spec.startswith("ckpt:"):
        return "cotrained"
    raise ValueError("unknown policy spec %r in eval JSON" % spec)


def mean_2sigma(values):
    n = len(values)
    if n == 0:
        return float("nan"), float("nan")
    m = sum(values) / n
    var = sum((v - m) ** 2 for v in values) / n
    return m, 2.0 * math.sqrt(var)


def load_matrix(path):
    """{(target_role, observer_role): cell dict} of one eval JSON."""
    with open(path) as f:
        doc = json.load(f)
    if "cells" not in doc:
        raise ValueError("%s: no 'cells' key" % path)
    m = {}
    for c in doc["cells"]:
        for k in ("observer", "target", "episodes", "return_mean", "return_2sigma", "ospa_mean",
                  "ospa_2sigma"):
            if k not in c:
                raise ValueError("%s: a cell lacks '%s'" % (path, k))
        key = (role_of(c["target"]), role_of(c["observer"]))
        m[key] = c
    missing = [(t, o) for t in ROLES for o in ROLES if (t, o) not in m]
    if missing:
        raise ValueError("%s: missing cells (target, observer) %s" % (path, missing))
    return m


def median_run(names, returns):
    order = sorted(range(len(names)), key=lambda i: (returns[i], i))
    return names[order[(len(order) - 1) // 2]]


def aggregate(runs):
    """runs: list of (name, matrix). Returns the results dictionary."""
    if not runs:
        raise ValueError("no runs to aggregate")
    names = [n for n, _ in runs]
    res = {"runs": names, "roles": ROLES, "episodes": None,
           "table1": {}, "table2": {}, "table3": {}, "per_run": {}}
    res["episodes"] = runs[0][1][("cotrained", "cotrained")]["episodes"]
    for t in ROLES:
        res["table1"][t], res["table2"][t], res["table3"][t] = {}, {}, {}
        for o in ROLES:
            rm = [m[(t, o)]["return_mean"] for _, m in runs]
            r2 = [m[(t, o)]["return_2sigma"] for _, m in runs]
            om = [m[(t, o)]["ospa_mean"] for _, m in runs]
            mu, s2 = mean_2sigma(rm)
            res["table1"][t][o] = {"mean": mu, "two_sigma_runs": s2, "per_run": rm}
            res["table2"][t][o] = {"mean_two_sigma_episodes": sum(r2) / len(r2), "per_run": r2}
            mu, s2 = mean_2sigma(om)
            res["table3"][t][o] = {"mean": mu, "two_sigma_runs": s2, "per_run": om}
    cc = [m[("cotrained", "cotrained")]["return_mean"] for _, m in runs]
    res["median_run"] = median_run(names, cc)
    res["median_rule"] = "median of co-trained vs co-trained mean return over runs; lower median for even R"
    # The done-when check: per run, co-trained observer beats P observer on return and OSPA.
    checks = []
    for n, m in runs:
        for t in ROLES:
            checks.append({"run": n, "target": t,
                           "return_beats_p": m[(t, "cotrained")]["return_mean"] > m[(t, "p")]["return_mean"],
                           "ospa_below_p": m[(t, "cotrained")]["ospa_mean"] < m[(t, "p")]["ospa_mean"]})
    res["checks"] = checks
    res["exceptions"] = [c for c in checks if not (c["return_beats_p"] and c["ospa_below_p"])]
    for n, m in runs:
        res["per_run"][n] = {"%s|%s" % (t, o): {k: m[(t, o)][k] for k in (
            "return_mean", "return_2sigma", "ospa_mean", "ospa_2sigma", "length_mean") if k in m[(t, o)]}
            for t in ROLES for o in ROLES}
    return res


def _header(title, note):
    lines = ["# " + title, "", note, "",
             "| Target \\ Observer | " + " | ".join(LABELS[o] for o in ROLES) + " |",
             "|---|" + "---|" * len(ROLES)]
    return lines


def table_md(res, which):
    n = len(res["runs"])
    e = res["episodes"]
    if which == 1:
        lines = _header("Table 1: mean observer episode return",
                        "mu +- 2 sigma: mean over %d runs of each run's mean over %s episodes; "
                        "2 sigma over runs." % (n, e))
        for t in ROLES:
            cells = ["%.2f +- %.1f" % (res["table1"][t][o]["mean"], res["table1"][t][o]["two_sigma_runs"])
                     for o in ROLES]
            lines.append("| %s | %s |" % (LABELS[t], " | ".join(cells)))
    elif which == 2:
        lines = _header("Table 2: observer return, 2 sigma over episodes",
                        "+- 2 sigma over %s test episodes of one run, mean over %d runs "
                        "(per-run values in results.json)." % (e, n))
        for t in ROLES:
            cells = ["+- %.1f" % res["table2"][t][o]["mean_two_sigma_episodes"] for o in ROLES]
            lines.append("| %s | %s |" % (LABELS[t], " | ".join(cells)))
    else:
        lines = _header("Table 3: mean OSPA (c = 500 m)",
                        "mu +- 2 sigma in m: mean over %d runs of each run's mean over %s episodes; "
                        "2 sigma over runs. Lower is better." % (n, e))
        for t in ROLES:
            cells = ["%.0f +- %.0f" % (res["table3"][t][o]["mean"], res["table3"][t][o]["two_sigma_runs"])
                     for o in ROLES]
            lines.append("| %s | %s |" % (LABELS[t], " | ".join(cells)))
    lines += ["", "Median-return run: %s (%s)." % (res["median_run"], res["median_rule"]), ""]
    return "\n".join(lines)


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("runs", nargs="+", help="NAME=EVAL.json per run")
    a = ap.parse_args(argv)
    runs = []
    for item in a.runs:
        if "=" not in item:
            ap.error("expected NAME=EVAL.json, got %r" % item)
        name, path = item.split("=", 1)
        try:
            runs.append((name, load_matrix(path)))
        except (OSError, ValueError) as e:
            print("repro_aggregate.py: error: %s" % e, file=sys.stderr)
            return 1
    res = aggregate(runs)
    os.makedirs(a.out, exist_ok=True)
    for i in (1, 2, 3):
        with open(os.path.join(a.out, "table%d.md" % i), "w") as f:
            f.write(table_md(res, i))
    with open(os.path.join(a.out, "results.json"), "w") as f:
        json.dump(res, f, indent=2, sort_keys=True)
        f.write("\n")
    print("repro_aggregate.py: %d runs, median run %s, %d exception(s) to 'co-trained beats P'"
          % (len(runs), res["median_run"], len(res["exceptions"])))
    return 0


if __name__ == "__main__":
    cli_common.run(main)
