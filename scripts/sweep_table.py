#!/usr/bin/python3
"""The sweep table of one or more reproductions (scripts/reproduce.sh output directories).

For each directory (one config, R training runs) it reads results.json (each run's 3 x 3 cross-play
matrix, scripts/repro_aggregate.py), crossrun.json (every run's co-trained observer and the
P-controller observer against every run's co-trained target, `cotrain eval --format json`) and each
run's metrics.csv, and reports:

  * in how many runs the co-trained observer beats the P-controller observer, in return and in OSPA,
    against the co-trained (its own partner), P-controller and random targets;
  * those cells' means with 2 sigma over runs (sigma with ddof = 0, as everywhere in cotrain);
  * the adversary ratio: the P-controller observer's return against the run's co-trained target
    over its return against the P-controller target (the paper: 46.9 / 130.9 = 0.36);
  * each agent's critic: explained variance, mean of the last 20 iterations of metrics.csv;
  * generalisation: each run's observer against the *other* runs' co-trained targets, pair by pair
    against the P-controller observer on the same targets.

Usage:
  sweep_table.py DIR                 writes DIR/summary.md and DIR/summary.json
  sweep_table.py --compare OUT DIR1 DIR2 ...
                                     writes OUT/summary.md (one table per DIR and a comparison)
"""
import argparse
import csv
import json
import math
import os
import sys

TARGETS = ["cotrained", "p", "random"]
TARGET_LABELS = {"cotrained": "co-trained (own partner)", "p": "P-controller", "random": "random"}
LAST_ITERATIONS = 20
# The bars for the default config ("Done when").
BARS = {"critic_ev": 0.2, "critic_runs": 0.9, "beats_p_runs": 0.9, "random_return": 150.0,
        "adversary_ratio": 0.5, "generalisation_pairs": 0.9}


def mean_2sigma(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    if not values:
        return float("nan"), float("nan")
    m = sum(values) / len(values)
    return m, 2.0 * math.sqrt(sum((v - m) ** 2 for v in values) / len(values))


def run_of_spec(spec):
    """'ts:/.../runs/run-3/export/observer.pt' -> 'run-3'; 'p' -> 'p'."""
    if spec in ("p", "random"):
        return spec
    parts = spec.split(":", 1)[-1].replace("\\", "/").split("/")
    if "export" in parts:
        return parts[parts.index("export") - 1]
    raise ValueError("cannot tell the run of policy spec %r" % spec)


def critic_ev(metrics_csv, agent):
    """Mean explained variance of `agent`'s critic over the last LAST_ITERATIONS rows."""
    try:
        with open(metrics_csv) as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return float("nan")
    col = agent + "_explained_var"
    vals = [float(r[col]) for r in rows[-LAST_ITERATIONS:] if r.get(col) not in (None, "", "nan")]
    return sum(vals) / len(vals) if vals else float("nan")


def summarize(directory):
    with open(os.path.join(directory, "results.json")) as f:
        res = json.load(f)
    runs = res["runs"]
    per = res["per_run"]
    s = {"directory": os.path.abspath(directory), "runs": runs, "episodes": res["episodes"]}
    s["config"] = ""
    params = os.path.join(directory, "params.txt")
    if os.path.exists(params):
        with open(params) as f:
            s["params"] = f.read().strip().splitlines()
    cells = {}
    for t in TARGETS:
        co = [per[r]["%s|cotrained" % t] for r in runs]
        p = [per[r]["%s|p" % t] for r in runs]
        cells[t] = {
            "co_return": mean_2sigma([c["return_mean"] for c in co]),
            "p_return": mean_2sigma([c["return_mean"] for c in p]),
            "co_ospa": mean_2sigma([c["ospa_mean"] for c in co]),
            "p_ospa": mean_2sigma([c["ospa_mean"] for c in p]),
            "beats_return": sum(a["return_mean"] > b["return_mean"] for a, b in zip(co, p)),
            "beats_ospa": sum(a["ospa_mean"] < b["ospa_mean"] for a, b in zip(co, p)),
        }
    s["cells"] = cells
    s["beats_all"] = sum(
        all(per[r]["%s|cotrained" % t]["return_mean"] > per[r]["%s|p" % t]["return_mean"] and
            per[r]["%s|cotrained" % t]["ospa_mean"] < per[r]["%s|p" % t]["ospa_mean"] for t in TARGETS)
        for r in runs)
    ratios = [per[r]["cotrained|p"]["return_mean"] / per[r]["p|p"]["return_mean"] for r in runs]
    s["adversary_ratio"] = mean_2sigma(ratios)
    s["adversary_ratio_per_run"] = ratios
    # Ratio of the means over runs (what the paper's 46.9 / 130.9 is).
    s["adversary_ratio_of_means"] = cells["cotrained"]["p_return"][0] / cells["p"]["p_return"][0]
    evs = {}
    for agent in ("observer", "target"):
        v = [critic_ev(os.path.join(directory, "runs", r, "metrics.csv"), agent) for r in runs]
        evs[agent] = {"per_run": v, "mean": mean_2sigma(v)[0],
                      "runs_at_least": sum(x >= BARS["critic_ev"] for x in v if not math.isnan(x))}
    s["critic_ev"] = evs
    cross_path = os.path.join(directory, "crossrun.json")
    s["generalisation"] = None
    if os.path.exists(cross_path):
        with open(cross_path) as f:
            cross = json.load(f)
        m = {}
        for c in cross["cells"]:
            m[(run_of_spec(c["target"]), run_of_spec(c["observer"]))] = c
        pairs = won_return = won_ospa = 0
        co_r, p_r, per_run = [], [], {}
        for i in runs:
            wins = 0
            for j in runs:
                if i == j or (j, i) not in m or (j, "p") not in m:
                    continue
                a, b = m[(j, i)], m[(j, "p")]
                pairs += 1
                won_return += a["return_mean"] > b["return_mean"]
                won_ospa += a["ospa_mean"] < b["ospa_mean"]
                wins += a["return_mean"] > b["return_mean"]
                co_r.append(a["return_mean"])
                p_r.append(b["return_mean"])
            per_run[i] = wins
        s["generalisation"] = {"pairs": pairs, "won_return": won_return, "won_ospa": won_ospa,
                               "co_return": mean_2sigma(co_r), "p_return": mean_2sigma(p_r),
                               "wins_per_run": per_run, "episodes": cross["cells"][0]["episodes"]}
    return s


def fmt_ms(ms, digits=1):
    return "%.*f ± %.*f" % (digits, ms[0], digits, ms[1])


def summary_md(s, name=None):
    n = len(s["runs"])
    lines = []
    title = name or os.path.basename(s["directory"].rstrip("/"))
    lines += ["## %s: %d runs" % (title, n), ""]
    for p in s.get("params", []):
        lines.append("- `%s`" % p)
    lines += ["", "| target | co-trained observer return | P observer return | co-trained OSPA (m) | "
              "P OSPA (m) | co beats P: return | co beats P: OSPA |", "|---|---|---|---|---|---|---|"]
    for t in TARGETS:
        c = s["cells"][t]
        lines.append("| %s | %s | %s | %s | %s | %d/%d | %d/%d |" % (
            TARGET_LABELS[t], fmt_ms(c["co_return"]), fmt_ms(c["p_return"]), fmt_ms(c["co_ospa"], 0),
            fmt_ms(c["p_ospa"], 0), c["beats_return"], n, c["beats_ospa"], n))
    g = s["generalisation"]
    if g:
        lines.append("| other runs' co-trained targets (%d pairs) | %s | %s | | | %d/%d | %d/%d |" % (
            g["pairs"], fmt_ms(g["co_return"]), fmt_ms(g["p_return"]), g["won_return"], g["pairs"],
            g["won_ospa"], g["pairs"]))
    lines.append("")
    ev = s["critic_ev"]
    lines.append("- runs in which the co-trained observer beats the P observer against all three "
                 "targets in return and OSPA: **%d/%d**" % (s["beats_all"], n))
    lines.append("- adversary ratio (P observer vs co-trained target / vs P target): %s per run, "
                 "%.2f of the means; runs <= %.1f: %d/%d" % (
                     fmt_ms(s["adversary_ratio"], 2), s["adversary_ratio_of_means"],
                     BARS["adversary_ratio"],
                     sum(r <= BARS["adversary_ratio"] for r in s["adversary_ratio_per_run"]), n))
    lines.append("- critic explained variance, mean of the last %d iterations: observer %.2f "
                 "(runs >= %.1f: %d/%d), target %.2f (%d/%d)" % (
                     LAST_ITERATIONS, ev["observer"]["mean"], BARS["critic_ev"],
                     ev["observer"]["runs_at_least"], n, ev["target"]["mean"],
                     ev["target"]["runs_at_least"], n))
    lines.append("- episodes per cell: %s (3 x 3 matrices)%s" % (
        s["episodes"], ", %s (cross-run)" % g["episodes"] if g else ""))
    lines.append("")
    return "\n".join(lines)


def comparison_md(summaries):
    lines = ["## Comparison", "",
             "Runs out of R in which the co-trained observer beats the P-controller observer (return / "
             "OSPA) against each target; generalisation = pairs (observer of run i, co-trained target of "
             "run j != i) won on return; critic EV = runs with explained variance >= 0.2 (last 20 "
             "iterations).", "",
             "| config | R | own target | P target | random target | all three | random-target return "
             "| other runs' targets | adversary ratio | critic EV obs / tgt |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in summaries:
        n = len(s["runs"])
        c = s["cells"]
        g = s["generalisation"]
        gen = "%d/%d (%.0f%%)" % (g["won_return"], g["pairs"], 100.0 * g["won_return"] / g["pairs"]) \
            if g and g["pairs"] else "-"
        ev = s["critic_ev"]
        lines.append("| %s | %d | %d/%d | %d/%d | %d/%d | %d | %.1f | %s | %.2f | %d / %d |" % (
            name, n, c["cotrained"]["beats_return"], c["cotrained"]["beats_ospa"],
            c["p"]["beats_return"], c["p"]["beats_ospa"], c["random"]["beats_return"],
            c["random"]["beats_ospa"], s["beats_all"], c["random"]["co_return"][0], gen,
            s["adversary_ratio_of_means"], ev["observer"]["runs_at_least"],
            ev["target"]["runs_at_least"]))
    lines.append("")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--compare", metavar="OUT", help="write OUT/summary.md comparing the directories")
    ap.add_argument("dirs", nargs="+", help="scripts/reproduce.sh output directories")
    a = ap.parse_args(argv)
    summaries = []
    for d in a.dirs:
        try:
            summaries.append((os.path.basename(os.path.normpath(d)), summarize(d)))
        except (OSError, ValueError, KeyError) as e:
            print("sweep_table: %s: %s" % (d, e), file=sys.stderr)
            return 1
    if a.compare:
        os.makedirs(a.compare, exist_ok=True)
        text = "# Sweep\n\n" + comparison_md(summaries) + "\n".join(
            summary_md(s, name) for name, s in summaries)
        with open(os.path.join(a.compare, "summary.md"), "w") as f:
            f.write(text)
        with open(os.path.join(a.compare, "summary.json"), "w") as f:
            json.dump({name: s for name, s in summaries}, f, indent=2, sort_keys=True)
            f.write("\n")
        print(text)
        return 0
    for d, (name, s) in zip(a.dirs, summaries):
        text = summary_md(s, name)
        with open(os.path.join(d, "summary.md"), "w") as f:
            f.write(text)
        with open(os.path.join(d, "summary.json"), "w") as f:
            json.dump(s, f, indent=2, sort_keys=True)
            f.write("\n")
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
