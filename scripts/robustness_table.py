#!/usr/bin/python3
"""The exploitability table of docs/robustness.md from `cotrain exploit` outputs.

Usage: /usr/bin/python3 scripts/robustness_table.py ROOT

ROOT holds one directory per best-response run, ex-<group>-<k>/exploit.json, with group one of
co (co-trained observers), pool (co-trained with the opponent pool on), p (the P-controller
observer), random (the random observer). Prints a Markdown table: per run the observer's return
against its own partner, the P-controller target, the random target and its best response (with
2 sigma over the episodes), the OSPA against the best response and the return lost to it; per
group the mean and the standard deviation over runs.
"""
import glob
import json
import os
import statistics
import sys

GROUPS = [("co", "co-trained"), ("pool", "co-trained, opponent pool on"),
          ("p", "P-controller"), ("random", "random")]


def cell(v):
    return "n/a" if v is None else f"{v:.2f}"


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    print("| observer | run | vs own partner | vs P-controller target | vs random target | "
          "vs best response | OSPA vs best response (m) | lost to BR (vs P target) | "
          "lost to BR (vs partner) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key, label in GROUPS:
        rows = []
        for path in sorted(glob.glob(os.path.join(root, f"ex-{key}-*", "exploit.json"))):
            name = os.path.basename(os.path.dirname(path))[3:]
            with open(path) as f:
                j = json.load(f)
            br = j["best_response"]["runs"][0]
            part = j["opponents"]["partner"]
            r = dict(partner=part["observer_return"]["mean"] if part else None,
                     p=j["opponents"]["p"]["observer_return"]["mean"],
                     rnd=j["opponents"]["random"]["observer_return"]["mean"],
                     br=br["observer_return"]["mean"], br2s=br["observer_return"]["two_sigma"],
                     ospa=br["ospa"]["mean"], lp=j["exploitability"]["p"],
                     lpart=j["exploitability"]["partner"])
            rows.append(r)
            print(f"| {label} | {name} | {cell(r['partner'])} | {cell(r['p'])} | "
                  f"{cell(r['rnd'])} | {r['br']:.2f} ± {r['br2s']:.2f} | {r['ospa']:.1f} | "
                  f"{r['lp']:.2f} | {cell(r['lpart'])} |")
        if len(rows) < 2:
            continue

        def agg(k, bold=True):
            if rows[0][k] is None:
                return "n/a"
            vals = [x[k] for x in rows]
            m, sd = statistics.mean(vals), statistics.pstdev(vals)
            return f"**{m:.2f}** ± {sd:.2f}" if bold else f"{m:.1f} ± {sd:.1f}"

        print(f"| {label} | mean ± sd over {len(rows)} | {agg('partner')} | {agg('p')} | "
              f"{agg('rnd')} | {agg('br')} | {agg('ospa', False)} | {agg('lp')} | "
              f"{agg('lpart')} |")


if __name__ == "__main__":
    main()
