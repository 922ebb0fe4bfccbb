#!/usr/bin/python3
"""Markdown tables of a reproduction (repro_aggregate.py's results.json) beside the paper's Tables
1-3, the per-run numbers and the done-when check, for docs/results.md.

Usage: repro_compare.py --results results.json
"""
import json
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

ROLES = ["cotrained", "p", "random"]
LABEL = {"cotrained": "Co-Training", "p": "P-controller", "random": "Random"}
# Paper, rows targets, columns observers.
PAPER_T1 = {"cotrained": ["146.34 ± 15.1", "46.90 ± 5.6", "28.21 ± 5.1"],
            "p": ["153.79 ± 39.6", "130.93 ± 0.0", "22.29 ± 0.0"],
            "random": ["151.74 ± 21.6", "54.44 ± 0.0", "28.51 ± 0.0"]}
PAPER_T2 = {"cotrained": ["± 10.7", "± 10.4", "± 37.0"],
            "p": ["± 11.9", "± 5.6", "± 29.8"],
            "random": ["± 6.6", "± 18.7", "± 37.9"]}
PAPER_T3 = {"cotrained": ["271 ± 94", "425 ± 28", "471 ± 25"],
            "p": ["158 ± 93", "348 ± 0", "464 ± 0"],
            "random": ["194 ± 50", "457 ± 0", "453 ± 0"]}


def header():
    return ["| Target \\ Observer | Co-Training (ours) | (paper) | P-controller (ours) | (paper) | "
            "Random (ours) | (paper) |", "|---|---|---|---|---|---|---|"]


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", required=True)
    a = ap.parse_args(argv)
    try:
        with open(a.results) as f:
            r = json.load(f)
    except (OSError, ValueError) as e:
        print("repro_compare.py: error: %s" % e, file=sys.stderr)
        return 1
    out = []
    n = len(r["runs"])
    out.append("### Table 1: mean observer episode return (2 sigma over %d runs)" % n)
    out += [""] + header()
    for t in ROLES:
        cells = []
        for j, o in enumerate(ROLES):
            c = r["table1"][t][o]
            cells += ["%.2f ± %.1f" % (c["mean"], c["two_sigma_runs"]), PAPER_T1[t][j]]
        out.append("| %s | %s |" % (LABEL[t], " | ".join(cells)))
    out += ["", "### Table 2: observer return, 2 sigma over the %s episodes of one run (mean over %d runs)"
            % (r["episodes"], n), ""] + header()
    for t in ROLES:
        cells = []
        for j, o in enumerate(ROLES):
            cells += ["± %.1f" % r["table2"][t][o]["mean_two_sigma_episodes"], PAPER_T2[t][j]]
        out.append("| %s | %s |" % (LABEL[t], " | ".join(cells)))
    out += ["", "### Table 3: mean OSPA, c = 500 m (2 sigma over %d runs; lower is better)" % n, ""]
    out += header()
    for t in ROLES:
        cells = []
        for j, o in enumerate(ROLES):
            c = r["table3"][t][o]
            cells += ["%.0f ± %.0f" % (c["mean"], c["two_sigma_runs"]), PAPER_T3[t][j]]
        out.append("| %s | %s |" % (LABEL[t], " | ".join(cells)))
    out += ["", "### Per run: observer return / OSPA (m)", "",
            "| run | co vs co | P obs vs co target | co obs vs P target | P obs vs P target | "
            "co obs vs random target | P obs vs random target |", "|---|---|---|---|---|---|---|"]
    exc = {(e["run"], e["target"]) for e in r["exceptions"]}
    for name in r["runs"]:
        pr = r["per_run"][name]
        cells = []
        for t in ROLES:
            for o in ("cotrained", "p"):
                c = pr["%s|%s" % (t, o)]
                s = "%.1f / %.0f" % (c["return_mean"], c["ospa_mean"])
                if o == "cotrained" and (name, t) in exc:
                    s = "**" + s + "**"
                cells.append(s)
        label = name + (" (median)" if name == r["median_run"] else "")
        out.append("| %s | %s |" % (label, " | ".join(cells)))
    ret_ok = sum(c["return_beats_p"] for c in r["checks"])
    ospa_ok = sum(c["ospa_below_p"] for c in r["checks"])
    out += ["", "Co-trained observer beats the P-controller observer: return in %d of %d run/target pairs, "
            "OSPA in %d of %d; exceptions (bold): %s." % (
                ret_ok, len(r["checks"]), ospa_ok, len(r["checks"]),
                ", ".join("%s vs %s target (return %s, OSPA %s)" % (
                    e["run"], e["target"], "ok" if e["return_beats_p"] else "lower",
                    "ok" if e["ospa_below_p"] else "higher") for e in r["exceptions"]) or "none")]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    cli_common.run(main)
