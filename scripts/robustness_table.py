#!/usr/bin/python3
"""The exploitability table of docs/robustness.md from `cotrain exploit` outputs.

Usage: /usr/bin/python3 scripts/robustness_table.py ROOT

ROOT holds one directory per best-response run, ex-<group>-<k>/exploit.json, with group one of
co (co-trained observers), pool (co-trained with the opponent pool on at its defaults), strong
(the pool with probability 0.8 and a snapshot every 5 iterations), p (the P-controller
observer), random (the random observer); a run may hold several best-response seeds (`exploit
--seeds N`). Prints a Markdown table: per run the observer's return against its own partner, the
P-controller target, the random target, its best responses (mean over their seeds) and its worst
best response (the lowest), the OSPA against the best responses and the return lost to them (mean
over seeds); per group the mean and the standard deviation over runs.
"""
import glob
import json
import os
import statistics
import sys

import cli_common  # scripts/: one-line errors, exit 2

GROUPS = [("co", "co-trained"), ("pool", "co-trained, opponent pool on"),
          ("strong", "co-trained, pool p 0.8 every 5"), ("p", "P-controller"),
          ("random", "random")]


def cell(v):
    return "n/a" if v is None else f"{v:.2f}"


def main():
    if sys.argv[1:2] in (["-h"], ["--help"]):
        print(__doc__.strip())
        return 0
    if len(sys.argv) != 2 or sys.argv[1].startswith("-"):
        cli_common.fail("expected one argument, ROOT, the directory of the best-response runs, got %s "
                        "(see robustness_table.py --help)" % (" ".join(sys.argv[1:]) or "none"))
    root = sys.argv[1]
    if not os.path.isdir(root):
        cli_common.fail("'%s' is not a directory" % root)
    print("| observer | run | BR seeds | vs own partner | vs P-controller target | "
          "vs random target | vs best response (mean) | vs worst best response | "
          "OSPA vs best response (m) | lost to BR (vs P target) | lost to BR (vs partner) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for key, label in GROUPS:
        rows = []
        for path in sorted(glob.glob(os.path.join(root, f"ex-{key}-*", "exploit.json"))):
            name = os.path.basename(os.path.dirname(path))[3:]
            with open(path) as f:
                j = json.load(f)
            b = j["best_response"]
            part = j["opponents"]["partner"]
            r = dict(partner=part["observer_return"]["mean"] if part else None,
                     p=j["opponents"]["p"]["observer_return"]["mean"],
                     rnd=j["opponents"]["random"]["observer_return"]["mean"],
                     br=b["observer_return_mean"], worst=b["observer_return_min"],
                     ospa=b["ospa_mean"], lp=j["exploitability"]["p"],
                     lpart=j["exploitability"]["partner"])
            rows.append(r)
            print(f"| {label} | {name} | {len(b['runs'])} | {cell(r['partner'])} | "
                  f"{cell(r['p'])} | {cell(r['rnd'])} | {r['br']:.2f} | {r['worst']:.2f} | "
                  f"{r['ospa']:.1f} | {r['lp']:.2f} | {cell(r['lpart'])} |")
        if len(rows) < 2:
            continue

        def agg(k, bold=True):
            if rows[0][k] is None:
                return "n/a"
            vals = [x[k] for x in rows]
            m, sd = statistics.mean(vals), statistics.pstdev(vals)
            return f"**{m:.2f}** ± {sd:.2f}" if bold else f"{m:.1f} ± {sd:.1f}"

        print(f"| {label} | mean ± sd over {len(rows)} | | {agg('partner')} | {agg('p')} | "
              f"{agg('rnd')} | {agg('br')} | {agg('worst')} | {agg('ospa', False)} | "
              f"{agg('lp')} | {agg('lpart')} |")


if __name__ == "__main__":
    cli_common.run(main)
