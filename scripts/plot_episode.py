#!/usr/bin/python3
"""Episode figure (the paper's qualitative figure, left half) from a `cotrain rollout --trace` CSV.

Both trajectories (observer blue, target red), the observer's pose and FOV wedge (opening alpha,
docs/model.md, section 6: a measurement iff |bearing| < alpha / 2) at regular intervals, the track estimate (est_px,
est_py) with 2-sigma ellipses of the position block [[p00, p01], [p01, p11]] of P at the same
instants, and the steps with a measurement marked on the target's trajectory.

Usage: plot_episode.py --trace TRACE.csv --out FILE.png [--episode 0] [--every 60] [--fov 1.4]
                       [--fov-length 400]
"""
import csv
import math
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Ellipse, Wedge  # noqa: E402
import numpy as np  # noqa: E402

NEEDED = ["episode", "t", "obs_x", "obs_y", "obs_phi", "tgt_x", "tgt_y", "tgt_phi", "measured",
          "est_px", "est_py", "p00", "p01", "p11", "r_obs"]


def read_episode(path, episode):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in NEEDED if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError("%s: missing trace columns %s" % (path, missing))
        rows = [r for r in reader if int(r["episode"]) == episode]
    if not rows:
        raise ValueError("%s: no rows of episode %d" % (path, episode))
    return {c: np.array([float(r[c]) for r in rows]) for c in NEEDED}


def ellipse_2sigma(px, py, p00, p01, p11, **kw):
    cov = np.array([[p00, p01], [p01, p11]])
    w, v = np.linalg.eigh(cov)
    w = np.clip(w, 0.0, None)
    ang = math.degrees(math.atan2(v[1, 1], v[0, 1]))
    return Ellipse((px, py), 2 * 2 * math.sqrt(w[1]), 2 * 2 * math.sqrt(w[0]), angle=ang, **kw)


def main(argv=None):
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--trace", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--episode", type=cli_common.count, default=0)
    ap.add_argument("--every", type=cli_common.positive_int, default=60, help="steps between FOV wedges and ellipses")
    ap.add_argument("--fov", type=float, default=1.4, help="FOV opening alpha, rad")
    ap.add_argument("--fov-length", type=float, default=400.0, help="wedge radius, m")
    ap.add_argument("--title", default=None)
    a = ap.parse_args(argv)
    try:
        e = read_episode(a.trace, a.episode)
    except (OSError, ValueError) as err:
        print("plot_episode.py: error: %s" % err, file=sys.stderr)
        return 1
    n = len(e["t"])
    fig, ax = plt.subplots(figsize=(6.5, 6.5), dpi=100)
    ax.plot(e["obs_x"], e["obs_y"], color="tab:blue", lw=1.0, alpha=0.6, label="observer")
    ax.plot(e["tgt_x"], e["tgt_y"], color="tab:red", lw=1.0, alpha=0.6, label="target")
    m = e["measured"] > 0.5
    ax.plot(e["tgt_x"][m], e["tgt_y"][m], ".", color="darkred", ms=2.5,
            label="measured steps (%d of %d)" % (int(m.sum()), n))
    ax.plot(e["est_px"], e["est_py"], color="tab:orange", lw=0.8, alpha=0.8, ls=":",
            label="track estimate")
    idx = list(range(0, n, max(1, a.every)))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    half = math.degrees(a.fov / 2.0)
    for k, i in enumerate(idx):
        phi = math.degrees(e["obs_phi"][i])
        ax.add_patch(Wedge((e["obs_x"][i], e["obs_y"][i]), a.fov_length, phi - half, phi + half,
                           facecolor="tab:blue", alpha=0.10, edgecolor="tab:blue", ls="--", lw=0.7,
                           label="observer FOV" if k == 0 else None))
        L = 0.35 * a.fov_length
        ax.annotate("", xy=(e["obs_x"][i] + L * math.cos(e["obs_phi"][i]),
                            e["obs_y"][i] + L * math.sin(e["obs_phi"][i])),
                    xytext=(e["obs_x"][i], e["obs_y"][i]),
                    arrowprops=dict(arrowstyle="->", color="tab:blue", lw=1.2))
        Lt = 0.25 * a.fov_length
        ax.annotate("", xy=(e["tgt_x"][i] + Lt * math.cos(e["tgt_phi"][i]),
                            e["tgt_y"][i] + Lt * math.sin(e["tgt_phi"][i])),
                    xytext=(e["tgt_x"][i], e["tgt_y"][i]),
                    arrowprops=dict(arrowstyle="->", color="tab:red", lw=1.2))
        ax.add_patch(ellipse_2sigma(e["est_px"][i], e["est_py"][i], e["p00"][i], e["p01"][i],
                                    e["p11"][i], facecolor="none", edgecolor="red", lw=0.9,
                                    label="estimate 2 sigma" if k == 0 else None))
        ax.plot(e["est_px"][i], e["est_py"][i], "p", color="red", ms=5)
        ax.text(e["obs_x"][i], e["obs_y"][i], " t=%d" % int(e["t"][i]), fontsize=6, color="navy")
    # The view spans both trajectories (plus one FOV length); a lost track's estimate and its
    # growing ellipses are clipped rather than shrinking the picture.
    xs = np.concatenate([e["obs_x"], e["tgt_x"]])
    ys = np.concatenate([e["obs_y"], e["tgt_y"]])
    cx, cy = 0.5 * (xs.min() + xs.max()), 0.5 * (ys.min() + ys.max())
    r = 0.5 * max(xs.max() - xs.min(), ys.max() - ys.min()) + a.fov_length
    ax.set_xlim(cx - r, cx + r)
    ax.set_ylim(cy - r, cy + r)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ret = float(np.sum(e["r_obs"]))
    ax.set_title(a.title or "episode %d: %d steps, observer return %.1f" % (a.episode, n, ret),
                 fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(a.out)
    print("plot_episode.py: wrote %s (%d steps, %d measured)" % (a.out, n, int(m.sum())))
    return 0


if __name__ == "__main__":
    cli_common.run(main)
