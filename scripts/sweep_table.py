#!/usr/bin/python3
"""The sweep table of one or more reproductions (scripts/reproduce.sh output directories).

For each directory (one config, R training runs) it reads results.json (each run's 3 x 3 cross-play
matrix, scripts/repro_aggregate.py), crossrun.json (every run's co-trained observer and the
P-controller observer against every run's co-trained target, `cotrain eval --format json`) and each
run's metrics.csv, and reports:

  * in how many runs the co-trained observer beats the P-controller observer, in return and in OSPA,
    against the co-trained (its own partner), P-controller and random targets;
  * those cells' means with 2 sigma over runs (sigma with ddof = 0, as everywhere in cotrain);
  * the P-observer ratio: the P-controller observer's return against the run's co-trained target
    over its return against the P-controller target (the paper's adversary measure, 46.9 / 130.9 =
    0.36; with pool.fixed_observers [p] it scores the target against its own training partner);
  * the adversary against unseen observers: each run's co-trained target against the *other* runs'
    co-trained observers (which it never trained against), each pair's return over that observer's
    return against the P-controller target (crossrun.json), mean over pairs;
  * exploitability (when the runs have best responses, scripts/reproduce.sh --exploit-steps): per
    run the observer's worst case (its lowest return over the best-response targets trained
    against it) and mean, the same for the P-controller observer under the same budget; and the
    target's: the highest return a best-response observer trained against it reaches;
  * each agent's critic: explained variance, mean of the last 20 iterations of metrics.csv;
  * generalisation: each run's observer against the *other* runs' co-trained targets, pair by pair
    against the P-controller observer on the same targets.

Usage:
  sweep_table.py DIR                 writes DIR/summary.md and DIR/summary.json
  sweep_table.py --compare OUT DIR1 DIR2 ...
                                     writes OUT/summary.md (one table per DIR and a comparison)
"""
import csv
import json
import math
import os
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

TARGETS = ["cotrained", "p", "random"]
TARGET_LABELS = {"cotrained": "co-trained (own partner)", "p": "P-controller", "random": "random"}
LAST_ITERATIONS = 20
# The bars for the default config ("Done when").
BARS = {"critic_ev": 0.2, "critic_runs": 0.9, "beats_p_runs": 0.9, "random_return": 150.0,
        "adversary_ratio": 0.5, "generalisation_pairs": 0.95, "worst_case": 150.0,
        "worst_case_runs": 0.9, "worst_case_median": 250.0, "unseen_adversary": 0.6}


def median(values):
    values = sorted(v for v in values if v is not None and not math.isnan(v))
    if not values:
        return float("nan")
    n = len(values)
    return values[n // 2] if n % 2 else 0.5 * (values[n // 2 - 1] + values[n // 2])


def read_exploit(directory):
    """An `cotrain exploit` output directory -> {"returns": [observer return per best response],
    "min", "max", "mean"}, or None when it has no exploit.json."""
    path = os.path.join(directory, "exploit.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        j = json.load(f)
    returns = [r["observer_return"]["mean"] for r in j["best_response"]["runs"]]
    return {"returns": returns, "min": min(returns), "max": max(returns),
            "mean": sum(returns) / len(returns), "steps": j["steps"], "seeds": j["seeds"]}


def exploitability(directory, runs):
    """Best responses of every run (runs/run-K/exploit-{observer,target}) and of the
    P-controller (exploit-p-{observer,target}); None when no run has any. A side's worst case is
    the observer's lowest return over its best-response targets (side "observer") or the highest
    return of the best-response observers trained against the target (side "target")."""
    out = {}
    for side, worst_of in (("observer", "min"), ("target", "max")):
        per = {r: read_exploit(os.path.join(directory, "runs", r, "exploit-" + side)) for r in runs}
        have = {r: e for r, e in per.items() if e}
        if not have:
            continue
        p = read_exploit(os.path.join(directory, "exploit-p-" + side))
        worst = {r: e[worst_of] for r, e in have.items()}
        first = next(iter(have.values()))
        out[side] = {"worst_per_run": worst, "mean_per_run": {r: e["mean"] for r, e in have.items()},
                     "worst_median": median(list(worst.values())),
                     "worst_mean": mean_2sigma(list(worst.values())),
                     "runs": len(have), "p_worst": p[worst_of] if p else None,
                     "p_mean": p["mean"] if p else None,
                     "steps": first["steps"], "seeds": len(first["seeds"])}
        if side == "observer":
            out[side]["runs_at_least"] = sum(v >= BARS["worst_case"] for v in worst.values())
    return out or None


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
    s["unseen_adversary"] = None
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
        # The adversary against observers it never trained with: target j against observer i != j,
        # relative to observer i against the P-controller target (both from this table).
        ratios, per_target = [], {}
        for j in runs:
            rs = [m[(j, i)]["return_mean"] / m[("p", i)]["return_mean"] for i in runs
                  if i != j and (j, i) in m and ("p", i) in m and m[("p", i)]["return_mean"] > 0]
            if rs:
                per_target[j] = sum(rs) / len(rs)
                ratios += rs
        s["unseen_adversary"] = None
        if ratios:
            s["unseen_adversary"] = {"ratio": mean_2sigma(ratios), "pairs": len(ratios),
                                     "per_target": per_target}
    s["exploitability"] = exploitability(directory, runs)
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
    ex = s.get("exploitability") or {}
    for side, what in (("observer", "**observer's worst case** (lowest return over %d best-response "
                                    "targets of %d steps each)"),
                       ("target", "target's worst case (highest return of %d best-response observers "
                                  "of %d steps each against it; lower is a stronger target)")):
        if side not in ex:
            continue
        e = ex[side]
        at_least = ""
        if side == "observer":
            at_least = ", runs >= %.0f: **%d/%d**; per run %s" % (
                BARS["worst_case"], e["runs_at_least"], e["runs"],
                " / ".join("%.1f" % e["worst_per_run"][r] for r in s["runs"] if r in e["worst_per_run"]))
        lines.append("- " + what % (e["seeds"], e["steps"]) + ": median %s, mean %s%s; the P-controller "
                     "%s under the same budget: %s" % (
                         ("**%.1f**" if side == "observer" else "%.1f") % e["worst_median"],
                         fmt_ms(e["worst_mean"]), at_least, side,
                         "%.1f" % e["p_worst"] if e["p_worst"] is not None else "not measured"))
    ua = s.get("unseen_adversary")
    if ua:
        lines.append("- **adversary against unseen observers** (co-trained target j vs observer i != j, "
                     "over observer i vs the P target; %d pairs): **%s** (goal <= %.1f)" % (
                         ua["pairs"], fmt_ms(ua["ratio"], 2), BARS["unseen_adversary"]))
    lines.append("- P-observer ratio (P observer vs co-trained target / vs P target; the paper's "
                 "measure, a training partner's score when pool.fixed_observers has p): %s per run, "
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
             "Ranked by the observer's worst case (median over runs of its lowest return against "
             "best-response targets; runs >= %.0f in brackets). Runs out of R in which the co-trained "
             "observer beats the P-controller observer (return / OSPA) against each target; "
             "generalisation = pairs (observer of run i, co-trained target of run j != i) won on "
             "return; unseen adversary = co-trained targets against other runs' observers, over those "
             "observers against the P target; P-observer ratio = the P observer against the "
             "co-trained target over against the P target; critic EV = runs with explained variance "
             ">= 0.2 (last 20 iterations)." % BARS["worst_case"], "",
             "| config | R | observer worst case | target worst case | own target | P target | "
             "random target | all three | random-target return | other runs' targets | "
             "unseen adversary | P-observer ratio | critic EV obs / tgt |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]

    def rank_key(item):
        ex = item[1].get("exploitability") or {}
        w = ex.get("observer", {}).get("worst_median", float("nan"))
        return -w if not math.isnan(w) else float("inf")

    for name, s in sorted(summaries, key=rank_key):
        n = len(s["runs"])
        c = s["cells"]
        g = s["generalisation"]
        gen = "%d/%d (%.0f%%)" % (g["won_return"], g["pairs"], 100.0 * g["won_return"] / g["pairs"]) \
            if g and g["pairs"] else "-"
        ev = s["critic_ev"]
        ex = s.get("exploitability") or {}
        ow = "%.1f (%d/%d)" % (ex["observer"]["worst_median"], ex["observer"]["runs_at_least"],
                               ex["observer"]["runs"]) if "observer" in ex else "-"
        tw = "%.1f" % ex["target"]["worst_median"] if "target" in ex else "-"
        ua = s.get("unseen_adversary")
        uas = "%.2f" % ua["ratio"][0] if ua else "-"
        lines.append("| %s | %d | %s | %s | %d/%d | %d/%d | %d/%d | %d | %.1f | %s | %s | %.2f | %d / %d |" % (
            name, n, ow, tw, c["cotrained"]["beats_return"], c["cotrained"]["beats_ospa"],
            c["p"]["beats_return"], c["p"]["beats_ospa"], c["random"]["beats_return"],
            c["random"]["beats_ospa"], s["beats_all"], c["random"]["co_return"][0], gen, uas,
            s["adversary_ratio_of_means"], ev["observer"]["runs_at_least"],
            ev["target"]["runs_at_least"]))
    lines.append("")
    return "\n".join(lines)


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--compare", metavar="OUT", help="write OUT/summary.md comparing the directories")
    ap.add_argument("dirs", nargs="+", help="scripts/reproduce.sh output directories")
    a = ap.parse_args(argv)
    summaries = []
    for d in a.dirs:
        try:
            summaries.append((os.path.basename(os.path.normpath(d)), summarize(d)))
        except (OSError, ValueError, KeyError) as e:
            print("sweep_table.py: error: %s: %s" % (d, e), file=sys.stderr)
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
    cli_common.run(main)
