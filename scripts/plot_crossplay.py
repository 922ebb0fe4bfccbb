#!/usr/bin/python3
"""Cross-play heatmaps from repro_aggregate.py's results.json: mean observer return (Table 1) and
mean OSPA (Table 3), rows targets, columns observers, each cell annotated mu +- 2 sigma over runs.

Usage: plot_crossplay.py --results results.json --out FILE.png
"""
import json
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LABELS = {"cotrained": "Co-Training", "p": "P-controller", "random": "Random"}


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--results", required=True)
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    try:
        with open(a.results) as f:
            res = json.load(f)
        roles = res["roles"]
        t1, t3 = res["table1"], res["table3"]
    except (OSError, ValueError, KeyError) as e:
        print("plot_crossplay.py: error: %s" % e, file=sys.stderr)
        return 1
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), dpi=100)
    for ax, tab, title, cmap, fmt in (
            (axes[0], t1, "mean observer return (higher is better)", "viridis", "%.1f\n+- %.1f"),
            (axes[1], t3, "mean OSPA, m (lower is better)", "viridis_r", "%.0f\n+- %.0f")):
        m = np.array([[tab[t][o]["mean"] for o in roles] for t in roles])
        s = np.array([[tab[t][o]["two_sigma_runs"] for o in roles] for t in roles])
        im = ax.imshow(m, cmap=cmap)
        fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
        ax.set_xticks(range(len(roles)))
        ax.set_xticklabels([LABELS[r] for r in roles])
        ax.set_yticks(range(len(roles)))
        ax.set_yticklabels([LABELS[r] for r in roles])
        ax.set_xlabel("observer")
        ax.set_ylabel("target")
        ax.set_title(title, fontsize=9)
        lo, hi = np.nanmin(m), np.nanmax(m)
        for i in range(len(roles)):
            for j in range(len(roles)):
                frac = (m[i, j] - lo) / (hi - lo) if hi > lo else 0.5
                if cmap.endswith("_r"):
                    frac = 1 - frac
                ax.text(j, i, fmt % (m[i, j], s[i, j]), ha="center", va="center", fontsize=8,
                        color="black" if frac > 0.5 else "white")
    fig.suptitle("cross-play over %d runs, %s episodes per cell" % (len(res["runs"]), res["episodes"]),
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out)
    print("plot_crossplay.py: wrote %s" % a.out)
    return 0


if __name__ == "__main__":
    cli_common.run(main)
