#!/usr/bin/python3
"""Explain an exported cotrain policy (docs/using-policies.md): saliency along an episode, and a pruned decision tree.

  /usr/bin/python3 scripts/explain.py saliency --policy observer.pt --trace t.csv --episode 0 --out DIR
  /usr/bin/python3 scripts/explain.py tree --policy observer.pt --grid 21 --out DIR [--trace t.csv]

Works for either agent (observer: 6 observations, target: 4), with or without the meta.json extra
file. Headless (matplotlib Agg). See docs/explain.md for the method, the choices and an example.
Needs only Debian's python3-torch, python3-sklearn, python3-matplotlib, python3-numpy.
"""
import argparse
import csv
import json
import math
import os
import re
import time

import cli_common  # scripts/: one-line errors, exit 2

np = matplotlib = plt = torch = None  # numpy, matplotlib, its pyplot, torch: _import_numeric()


def _import_numeric():
    """Imports numpy, matplotlib (headless) and torch into this module. They take seconds to load,
    so the command line imports them only after its arguments parsed (a bad one is reported at
    once); a program that imports this module gets them at import."""
    global np, matplotlib, plt, torch
    import numpy
    os.environ.setdefault("MPLBACKEND", "Agg")
    import matplotlib as mpl
    mpl.use("Agg")
    import matplotlib.cm  # noqa: F401  (matplotlib.cm and .colors are used as attributes)
    import matplotlib.colors  # noqa: F401
    import matplotlib.pyplot
    import torch as torch_module
    np, matplotlib, plt, torch = numpy, mpl, matplotlib.pyplot, torch_module


if __name__ != "__main__":
    _import_numeric()

# The model's defaults (docs/model.md, section 2); replaced by meta.json "env" values when the archive has them.
DEFAULT_ENV = {"kappa_base": 1.05, "d_max": 5000.0, "entropy_max": 50.0,
               "observer_omega_max": 0.25, "target_omega_max": 0.75}
OBS_DIM = {"observer": 6, "target": 4}
AGENT_OF_DIM = {6: "observer", 4: "target"}
TRACE_OBS_COLUMNS = {"observer": ["o_obs%d" % i for i in range(6)],
                     "target": ["o_tgt%d" % i for i in range(4)]}
# Short, file-friendly names of the raw observation entries (docs/model.md, section 7: the order of the observation).
OBS_NAMES = {"observer": ["omega_O", "kappa", "d_tilde", "sin_theta_tilde", "cos_theta_tilde", "S"],
             "target": ["omega_T", "d", "sin_theta_O", "cos_theta_O"]}
# Labels for figures (mathtext).
OBS_LABELS = {"observer": [r"$\omega_O/\omega_{max}$", r"$\kappa$", r"$\tilde d/d_{max}$",
                           r"$\sin\tilde\theta$", r"$\cos\tilde\theta$", r"$S/S_{max}$"],
              "target": [r"$\omega_T/\omega_{max}$", r"$d/d_{max}$", r"$\sin\theta_O$",
                         r"$\cos\theta_O$"]}


# ----------------------------------------------------------------------------------------------
# Loading a policy
# ----------------------------------------------------------------------------------------------
class Policy:
    """An exported TorchScript policy plus what we know about its observation space."""

    def __init__(self, path, agent=None):
        extra = {"meta.json": ""}
        self.path = path
        try:
            self.module = torch.jit.load(path, map_location="cpu", _extra_files=extra)
        except (RuntimeError, ValueError) as e:  # not there, not TorchScript, truncated
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            cli_common.fail("cannot use '%s' as a TorchScript policy: %s" % (path, first))
        self.module.eval()
        text = extra.get("meta.json", "")
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        self.meta = None
        if text and text.strip():
            try:
                self.meta = json.loads(text)
            except ValueError:
                self.meta = None
        self.n = self._decide_dim(agent)
        self.agent = AGENT_OF_DIM[self.n]
        self.env = dict(DEFAULT_ENV)
        env = (self.meta or {}).get("env", {}) if isinstance(self.meta, dict) else {}
        for key in ("kappa_base", "d_max", "entropy_max"):
            if isinstance(env.get(key), (int, float)):
                self.env[key] = float(env[key])
        for who in ("observer", "target"):
            sub = env.get(who, {})
            if isinstance(sub, dict) and isinstance(sub.get("omega_max"), (int, float)):
                self.env[who + "_omega_max"] = float(sub["omega_max"])
        self.omega_max = self.env[self.agent + "_omega_max"]

    def _probe(self, n):
        try:
            with torch.no_grad():
                mean, log_std = self.module.distribution(torch.zeros(2, n))
                act = self.module(torch.zeros(2, n))
            return (tuple(mean.shape) == (2, 1) and tuple(log_std.shape) == (2, 1)
                    and tuple(act.shape) == (2, 1))
        except Exception:  # noqa: BLE001 - any failure means "not this dimension"
            return False

    def _decide_dim(self, agent):
        """Observation dimension from --agent, meta.json, and probing the module; all must agree."""
        claims = {}
        if agent:
            claims["--agent"] = OBS_DIM[agent]
        m = self.meta if isinstance(self.meta, dict) else {}
        if m.get("agent") in OBS_DIM:
            claims["meta.agent"] = OBS_DIM[m["agent"]]
        if isinstance(m.get("observation_dim"), int):
            claims["meta.observation_dim"] = m["observation_dim"]
        if isinstance(m.get("observation_names"), list):
            claims["meta.observation_names"] = len(m["observation_names"])
        values = set(claims.values())
        if len(values) > 1:
            cli_common.fail("%s: contradictory observation dimensions %s"
                             % (self.path, claims))
        works = [n for n in (6, 4) if self._probe(n)]
        if values:
            n = values.pop()
            if n not in OBS_DIM.values():
                cli_common.fail("%s: observation dimension %d is neither 6 (observer) nor "
                                 "4 (target)" % (self.path, n))
            if n not in works:
                cli_common.fail("%s: the module does not accept a [B, %d] observation "
                                 "(stated by %s)" % (self.path, n, ", ".join(claims)))
            return n
        if len(works) == 1:
            return works[0]
        if not works:
            cli_common.fail("%s: the module accepts neither a [B, 6] nor a [B, 4] "
                             "observation through distribution() and forward()" % self.path)
        cli_common.fail("%s: no meta.json and the module accepts both 6 and 4 inputs; "
                         "pass --agent observer|target" % self.path)

    def actions(self, obs):
        """Deterministic actions forward(obs) = clamp(mean, -1, 1) for a float32 array [B, n]."""
        with torch.no_grad():
            out = self.module(torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)))
        return out.reshape(-1).numpy()

    def mean_gradients(self, obs):
        """d mean / d obs per row (one backward pass per row, so nothing depends on batching)."""
        obs = np.asarray(obs, dtype=np.float32)
        grads = np.zeros_like(obs, dtype=np.float64)
        means = np.zeros(len(obs))
        for i in range(len(obs)):
            x = torch.from_numpy(obs[i:i + 1].copy()).requires_grad_(True)
            mean, _ = self.module.distribution(x)
            (g,) = torch.autograd.grad(mean.sum(), x)
            grads[i] = g.numpy()[0]
            means[i] = float(mean.detach().reshape(-1)[0])
        return means, grads


# ----------------------------------------------------------------------------------------------
# Features of the tree: physical units, sin/cos merged into one angle
# ----------------------------------------------------------------------------------------------
class Feature:
    """One dimension of the grid / of the tree's input.

    kind "linear": observation entry obs[idx] = u; the tree sees u * scale (physical units).
    kind "angle":  observation entries (sin, cos) = obs[idx], obs[idx2]; the tree sees degrees.
    """

    def __init__(self, key, name, unit, kind, idx, scale=1.0, idx2=None, lo=None, hi=None):
        self.key, self.name, self.unit, self.kind = key, name, unit, kind
        self.idx, self.idx2, self.scale, self.lo, self.hi = idx, idx2, scale, lo, hi

    @property
    def label(self):
        return "%s [%s]" % (self.name, self.unit) if self.unit else self.name


def features_for(policy, kappa_min=0.0, s_range=(0.0, 1.0)):
    e = policy.env
    if policy.agent == "observer":
        return [Feature("omega", "omega_O", "rad/s", "linear", 0, policy.omega_max, lo=-1.0, hi=1.0),
                Feature("kappa", "kappa", "", "linear", 1, 1.0, lo=kappa_min, hi=1.0),
                Feature("d", "d_tilde", "m", "linear", 2, e["d_max"], lo=0.0, hi=1.0),
                Feature("theta", "theta_tilde", "deg", "angle", 3, idx2=4),
                Feature("S", "S", "nats", "linear", 5, e["entropy_max"], lo=s_range[0], hi=s_range[1])]
    return [Feature("omega", "omega_T", "rad/s", "linear", 0, policy.omega_max, lo=-1.0, hi=1.0),
            Feature("d", "d", "m", "linear", 1, e["d_max"], lo=0.0, hi=1.0),
            Feature("theta", "theta_O", "deg", "angle", 2, idx2=3)]


def angle_axis(g):
    """g angles uniform on the circle, centred on 0 (spacing 2 pi / g), all inside (-pi, pi)."""
    return 2.0 * math.pi * (np.arange(g) - (g - 1) / 2.0) / g


def grid_axes(features, grid, grid_angle=None):
    """The 1-D axes of the grid in observation units (u for linear features, radians for angles)."""
    axes = []
    for f in features:
        if f.kind == "angle":
            axes.append(angle_axis(grid_angle or grid))
        else:
            axes.append(np.linspace(f.lo, f.hi, grid))
    return axes


def grid_size(axes):
    return int(np.prod([len(a) for a in axes], dtype=np.int64))


def grid_points(features, axes, n_obs, start, stop):
    """Grid points start..stop-1 (C order over the axes): (obs float32 [b, n], phys float64 [b, m])."""
    idx = np.unravel_index(np.arange(start, stop, dtype=np.int64), tuple(len(a) for a in axes))
    obs = np.zeros((stop - start, n_obs), dtype=np.float32)
    phys = np.zeros((stop - start, len(features)))
    for j, (f, a) in enumerate(zip(features, axes)):
        v = a[idx[j]]
        if f.kind == "angle":
            obs[:, f.idx] = np.sin(v)
            obs[:, f.idx2] = np.cos(v)
            phys[:, j] = np.degrees(v)
        else:
            obs[:, f.idx] = v
            phys[:, j] = v * f.scale
    return obs, phys


def obs_to_phys(features, obs):
    obs = np.asarray(obs, dtype=np.float64)
    phys = np.zeros((len(obs), len(features)))
    for j, f in enumerate(features):
        if f.kind == "angle":
            phys[:, j] = np.degrees(np.arctan2(obs[:, f.idx], obs[:, f.idx2]))
        else:
            phys[:, j] = obs[:, f.idx] * f.scale
    return phys


# ----------------------------------------------------------------------------------------------
# Trace
# ----------------------------------------------------------------------------------------------
def read_trace(path):
    """Trace file (docs/model.md, "Trace files") -> dict column -> np.array (float, NaN for empty cells)."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [r for r in reader if r]
    cols = {}
    for j, name in enumerate(header):
        cols[name] = np.array([float(r[j]) if j < len(r) and r[j] != "" else np.nan for r in rows])
    return cols


def trace_observations(cols, agent, episode=None):
    names = TRACE_OBS_COLUMNS[agent]
    missing = [c for c in names if c not in cols]
    if missing:
        cli_common.fail("trace lacks the columns %s" % missing)
    mask = np.ones(len(cols[names[0]]), dtype=bool)
    if episode is not None:
        mask = cols["episode"] == episode
    return np.stack([cols[c][mask] for c in names], axis=1), mask


# ----------------------------------------------------------------------------------------------
# Saliency
# ----------------------------------------------------------------------------------------------
def normalise_saliency(grads):
    """Per step: |g_j| / max_j |g_j| (each row in [0, 1], its largest entry 1; all-zero rows stay 0)."""
    a = np.abs(np.asarray(grads, dtype=np.float64))
    m = a.max(axis=1, keepdims=True)
    return np.divide(a, m, out=np.zeros_like(a), where=m > 0)


def cmd_saliency(args):
    t0 = time.time()
    pol = Policy(args.policy, args.agent)
    cols = read_trace(args.trace)
    episodes = sorted(set(int(e) for e in cols["episode"]))
    if args.episode not in episodes:
        cli_common.fail("episode %d is not in %s (episodes: %s)"
                         % (args.episode, args.trace, episodes))
    obs, mask = trace_observations(cols, pol.agent, args.episode)
    if args.steps:
        try:
            a, b = (int(v) if v else None for v in args.steps.split(":"))
        except ValueError:
            cli_common.fail("--steps wants START:END (either may be empty), got %r" % args.steps)
        window = (cols["t"] >= (a if a is not None else -np.inf)) & (cols["t"] < (b if b is not None else np.inf))
        obs = obs[window[mask]]
        mask = mask & window
        if not mask.any():
            cli_common.fail("no step of episode %d in --steps %s" % (args.episode, args.steps))
    t = cols["t"][mask]
    means, grads = pol.mean_gradients(obs)
    sal = normalise_saliency(grads)
    acts = pol.actions(obs)
    names = OBS_NAMES[pol.agent]
    os.makedirs(args.out, exist_ok=True)
    csv_path = os.path.join(args.out, "saliency.csv")
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["episode", "t", "mean", "action"] + ["obs_" + n for n in names]
                   + ["grad_" + n for n in names] + ["sal_" + n for n in names])
        for i in range(len(t)):
            w.writerow([args.episode, int(t[i]), "%.9g" % means[i], "%.9g" % acts[i]]
                       + ["%.9g" % v for v in obs[i]] + ["%.9g" % v for v in grads[i]]
                       + ["%.6f" % v for v in sal[i]])
    trace_act_col = "a_obs" if pol.agent == "observer" else "a_tgt"
    ta = cols.get(trace_act_col, np.full(len(mask), np.nan))[mask]
    ok = ~np.isnan(ta)
    diff = float(np.max(np.abs(ta[ok] - acts[ok]))) if ok.any() else None
    mean_sal = sal.mean(axis=0)
    summary = {
        "policy": os.path.abspath(args.policy), "agent": pol.agent, "meta_json": pol.meta is not None,
        "trace": os.path.abspath(args.trace), "episode": args.episode, "steps": int(len(t)),
        "normalisation": "per step |g_j| / max_j |g_j|, g = d mean / d observation",
        "mean_saliency": {n: float(v) for n, v in zip(names, mean_sal)},
        "ranking": [names[j] for j in np.argsort(-mean_sal)],
        "mean_abs_gradient": {n: float(v) for n, v in zip(names, np.abs(grads).mean(axis=0))},
        "most_salient_share": {n: float(np.mean(np.argmax(sal, axis=1) == j)) for j, n in enumerate(names)},
        "trace_action_max_abs_diff": diff,
    }
    png_path = os.path.join(args.out, "saliency.png")
    plot_saliency(png_path, pol.agent, t, sal, acts, cols, mask, args)
    summary["seconds"] = round(time.time() - t0, 3)
    with open(os.path.join(args.out, "saliency.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    print("saliency: %s, episode %d, %d steps; mean normalised saliency: %s" % (
        pol.agent, args.episode, len(t),
        ", ".join("%s %.2f" % (n, v) for n, v in zip(names, mean_sal))))
    if diff is not None:
        print("policy vs trace %s: max |difference| %.3g (0 if the trace was played by this policy)"
              % (trace_act_col, diff))
    print("wrote %s, %s, %s (%.1f s)" % (csv_path, png_path, os.path.join(args.out, "saliency.json"),
                                          time.time() - t0))
    return summary


def plot_saliency(path, agent, t, sal, acts, cols, mask, args):
    fig = plt.figure(figsize=(8.0, 9.0))
    gs = fig.add_gridspec(3, 2, height_ratios=[1.1, 0.55, 2.6], width_ratios=[40, 1],
                          hspace=0.35, wspace=0.04)
    ax = fig.add_subplot(gs[0, 0])
    extent = [t[0] - 0.5, t[-1] + 0.5, sal.shape[1] - 0.5, -0.5]
    im = ax.imshow(sal.T, aspect="auto", cmap="viridis", vmin=0.0, vmax=1.0, extent=extent,
                   interpolation="nearest")
    ax.set_yticks(range(sal.shape[1]))
    ax.set_yticklabels(OBS_LABELS[agent])
    ax.set_title("%s policy: normalised saliency |da/do| / max (episode %d%s)"
                 % (agent, args.episode, ", steps %s" % args.steps if args.steps else ""))
    cax = fig.add_subplot(gs[0, 1])
    fig.colorbar(im, cax=cax)
    ax2 = fig.add_subplot(gs[1, 0], sharex=ax)
    ax2.plot(t, acts, color="k", lw=1.0, label="action (policy)")
    if "measured" in cols:
        meas = cols["measured"][mask] > 0.5
        ax2.fill_between(t, -1, 1, where=meas, color="tab:green", alpha=0.15, step="mid",
                         label="radar measurement")
    ax2.set_ylim(-1.1, 1.1)
    ax2.set_ylabel("a")
    ax2.set_xlabel("step t (2 s)")
    ax2.legend(loc="upper right", fontsize=7, ncol=2)
    ax3 = fig.add_subplot(gs[2, :])
    ox, oy = cols["obs_x"][mask], cols["obs_y"][mask]
    tx, ty = cols["tgt_x"][mask], cols["tgt_y"][mask]
    ax3.plot(ox, oy, color="tab:blue", lw=1.2, label="observer")
    ax3.plot(tx, ty, color="tab:red", lw=1.2, label="target")
    if "est_px" in cols:
        ax3.plot(cols["est_px"][mask], cols["est_py"][mask], color="tab:red", lw=0.8, ls=":",
                 label="target estimate")
    ax3.plot(ox[0], oy[0], "o", color="tab:blue", ms=5)
    ax3.plot(tx[0], ty[0], "o", color="tab:red", ms=5)
    ax3.plot(ox[-1], oy[-1], "x", color="tab:blue", ms=7)
    ax3.plot(tx[-1], ty[-1], "x", color="tab:red", ms=7)
    ax3.set_aspect("equal", adjustable="datalim")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_title("trajectories (o start, x end)")
    ax3.legend(loc="best", fontsize=8)
    ax3.grid(alpha=0.3)
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)


# ----------------------------------------------------------------------------------------------
# Decision tree
# ----------------------------------------------------------------------------------------------
def evaluate_grid(pol, features, axes, batch):
    n = grid_size(axes)
    y = np.empty(n, dtype=np.float32)
    for s in range(0, n, batch):
        e = min(n, s + batch)
        obs, _ = grid_points(features, axes, pol.n, s, e)
        y[s:e] = pol.actions(obs)
    return y


def select_alpha(X_tr, y_tr, X_va, y_va, path_samples, n_alphas, tolerance, seed, min_leaf):
    """Cost-complexity pruning with the strength chosen on held-out grid points.

    Candidate alphas come from cost_complexity_pruning_path on (a subsample of) the training points,
    spread evenly in log scale; each candidate tree is fitted on all training points and scored on
    the held-out points. Chosen: the largest alpha (smallest tree) whose held-out MSE is within
    tolerance * Var(held-out actions) of the best, i.e. it loses at most `tolerance` of R^2.
    """
    from sklearn.tree import DecisionTreeRegressor
    m = min(len(X_tr), path_samples)
    path = DecisionTreeRegressor(random_state=seed, min_samples_leaf=min_leaf) \
        .cost_complexity_pruning_path(X_tr[:m], y_tr[:m])
    alphas = np.unique(path.ccp_alphas[path.ccp_alphas > 0])
    alphas = alphas[:-1] if len(alphas) > 1 else alphas  # the last one prunes to the root
    if len(alphas) > n_alphas:
        logs = np.log(alphas)
        want = np.linspace(logs[0], logs[-1], n_alphas)
        alphas = np.unique(alphas[np.searchsorted(logs, want).clip(0, len(alphas) - 1)])
    candidates = np.concatenate([[0.0], alphas])
    var = float(np.var(y_va)) or 1.0
    rows, trees = [], []
    for a in candidates:
        tr = DecisionTreeRegressor(random_state=seed, min_samples_leaf=min_leaf, ccp_alpha=float(a))
        tr.fit(X_tr, y_tr)
        mse = float(np.mean((tr.predict(X_va) - y_va) ** 2))
        rows.append({"ccp_alpha": float(a), "leaves": int(tr.get_n_leaves()),
                     "depth": int(tr.get_depth()), "heldout_mse": mse, "heldout_r2": 1.0 - mse / var})
        trees.append(tr)
    best = min(r["heldout_mse"] for r in rows)
    ok = [i for i, r in enumerate(rows) if r["heldout_mse"] <= best + tolerance * var]
    chosen = max(ok, key=lambda i: (rows[i]["ccp_alpha"], -rows[i]["leaves"]))
    for i, r in enumerate(rows):
        r["chosen"] = i == chosen
    return trees[chosen], rows, chosen


def fidelity(y_true, y_pred):
    y_true = np.asarray(y_true, dtype=np.float64)
    y_pred = np.asarray(y_pred, dtype=np.float64)
    sse = float(np.sum((y_true - y_pred) ** 2))
    sst = float(np.sum((y_true - y_true.mean()) ** 2))
    return {"n": int(len(y_true)), "r2": (1.0 - sse / sst) if sst > 0 else (1.0 if sse == 0 else 0.0),
            "mae": float(np.mean(np.abs(y_true - y_pred)))}


def grid_fidelity(tree, features, axes, n_obs, y, batch):
    """R^2 and mean absolute error of the tree on the whole grid, in batches."""
    n, sse, sae = len(y), 0.0, 0.0
    for s in range(0, n, batch):
        e = min(n, s + batch)
        _, phys = grid_points(features, axes, n_obs, s, e)
        d = tree.predict(phys) - y[s:e].astype(np.float64)
        sse += float(np.sum(d * d))
        sae += float(np.sum(np.abs(d)))
    yd = y.astype(np.float64)
    sst = float(np.sum((yd - yd.mean()) ** 2))
    return {"n": int(n), "r2": (1.0 - sse / sst) if sst > 0 else (1.0 if sse == 0 else 0.0),
            "mae": sae / n}


def leaf_path(tree, leaf):
    """Root-to-leaf list of (feature, threshold, went_left)."""
    t = tree.tree_
    parent = {}
    for node in range(t.node_count):
        for child, left in ((t.children_left[node], True), (t.children_right[node], False)):
            if child >= 0:
                parent[child] = (node, left)
    steps = []
    node = leaf
    while node in parent:
        p, left = parent[node]
        steps.append((int(t.feature[p]), float(t.threshold[p]), left))
        node = p
    return steps[::-1]


def steps_since_measurement(kappa, k):
    if kappa <= 0:
        return float("inf")
    return -math.log(kappa) / math.log(k)


def describe_interval(f, lo, hi, pol):
    """Text of lo < x <= hi for one feature, in physical units (None bounds are open)."""
    k = pol.env["kappa_base"]
    if f.key == "kappa":
        parts = []
        if lo is not None and hi is not None:
            parts.append("%.3f < kappa <= %.3f" % (lo, hi))
        elif lo is not None:
            parts.append("kappa > %.3f" % lo)
        else:
            parts.append("kappa <= %.3f" % hi)
        # kappa = k^-dt_z is decreasing in dt_z: kappa <= c <=> dt_z >= s(c); kappa > c <=> dt_z < s(c).
        s_lo = steps_since_measurement(hi, k) if hi is not None else None
        s_hi = steps_since_measurement(lo, k) if lo is not None else None
        if s_lo is not None and s_hi is not None:
            parts.append("(%.1f <= steps since last measurement < %.1f)" % (s_lo, s_hi))
        elif s_lo is not None:
            parts.append("(steps since last measurement >= %.1f)" % s_lo)
        else:
            parts.append("(steps since last measurement < %.1f)" % s_hi)
        return " ".join(parts)
    if f.kind == "angle":
        fmt, unit = "%.1f", "°"
    elif f.key == "omega":
        fmt, unit = "%.4f", " rad/s"
    elif f.key == "d":
        fmt, unit = "%.0f", " m"
    else:
        fmt, unit = "%.2f", " nats"
    def v(x):
        return (fmt % x) + unit
    if lo is not None and hi is not None:
        s = "%s < %s <= %s" % (v(lo), f.name, v(hi))
    elif lo is not None:
        s = "%s > %s" % (f.name, v(lo))
    else:
        s = "%s <= %s" % (f.name, v(hi))
    if f.kind == "linear" and f.scale not in (0, 1.0):
        norm = f.name + "/" + ("omega_max" if f.key == "omega" else "d_max" if f.key == "d" else "S_max")
        if lo is not None and hi is not None:
            s += " (%.3f < %s <= %.3f)" % (lo / f.scale, norm, hi / f.scale)
        elif lo is not None:
            s += " (%s > %.3f)" % (norm, lo / f.scale)
        else:
            s += " (%s <= %.3f)" % (norm, hi / f.scale)
    return s


def leaf_rule(tree, leaf, features, pol):
    bounds = {}
    for feat, thr, left in leaf_path(tree, leaf):
        lo, hi = bounds.get(feat, (None, None))
        if left:
            hi = thr if hi is None else min(hi, thr)
        else:
            lo = thr if lo is None else max(lo, thr)
        bounds[feat] = (lo, hi)
    order = sorted(bounds)  # feature order of the observation
    clauses = [describe_interval(features[j], bounds[j][0], bounds[j][1], pol) for j in order]
    t = tree.tree_
    return {"leaf": int(leaf), "action": float(t.value[leaf][0][0]),
            "share_of_fit_points": float(t.n_node_samples[leaf] / t.n_node_samples[0]),
            "depth": len(leaf_path(tree, leaf)),
            "bounds": {features[j].label: [bounds[j][0], bounds[j][1]] for j in order},
            "text": " AND ".join(clauses) if clauses else "(always)"}


def strongest_rules(tree, features, pol, band=0.05, top=3):
    """Leaves of the strongest left (max action) and right (min action) turns.

    'Strongest': among the leaves whose action is within `band` of the extreme leaf value, the one
    covering most of the grid (ties of tiny leaves would otherwise pick an arbitrary corner)."""
    t = tree.tree_
    leaves = [i for i in range(t.node_count) if t.children_left[i] < 0]
    vals = np.array([t.value[i][0][0] for i in leaves])
    size = np.array([t.n_node_samples[i] for i in leaves])
    out = {}
    for name, sign in (("left", 1.0), ("right", -1.0)):
        ext = np.max(sign * vals)
        cand = [i for i in range(len(leaves)) if sign * vals[i] >= ext - band]
        cand.sort(key=lambda i: (-size[i], -sign * vals[i]))
        out[name] = [leaf_rule(tree, leaves[i], features, pol) for i in cand[:top]]
    return out


def recolour_dot(dot, tree, cmap):
    """Node fill colour by the node's action on a diverging map (blue -1 ... red +1)."""
    t = tree.tree_

    def repl(m):
        v = float(np.clip(t.value[int(m.group(1))][0][0], -1.0, 1.0))
        return '%s%sfillcolor="%s"' % (m.group(1), m.group(2), matplotlib.colors.to_hex(cmap((v + 1) / 2)))
    return re.sub(r'^(\d+)( \[label=.*?, )fillcolor="#[0-9a-fA-F]{6}"', repl, dot, flags=re.M)


def plot_tree_png(path, tree, features, depth, title):
    from sklearn.tree import plot_tree
    cmap = plt.get_cmap("coolwarm")
    t = tree.tree_
    shown = min(depth, tree.get_depth())
    width = max(10.0, min(40.0, 2.4 * 2 ** shown))
    fig, ax = plt.subplots(figsize=(width, 2.0 + 1.6 * (shown + 1)))
    anns = plot_tree(tree, max_depth=depth, feature_names=[f.label for f in features], filled=True,
                     impurity=False, node_ids=True, proportion=True, rounded=True, precision=2,
                     ax=ax, fontsize=8)
    for ann in anns:
        m = re.search(r"node #(\d+)", ann.get_text())
        if m:
            v = float(t.value[int(m.group(1))][0][0])
            ann.get_bbox_patch().set_facecolor(cmap((np.clip(v, -1, 1) + 1) / 2))
    sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(-1, 1))
    cb = fig.colorbar(sm, ax=ax, fraction=0.015, pad=0.01)
    cb.set_label("action (-1 right turn, +1 left turn)")
    ax.set_title(title)
    fig.savefig(path, dpi=70, bbox_inches="tight")
    plt.close(fig)


def cmd_tree(args):
    from sklearn.tree import export_graphviz, export_text
    torch.set_num_threads(max(1, args.threads))
    timings = {}
    t0 = time.time()
    pol = Policy(args.policy, args.agent)
    features = features_for(pol, args.kappa_min, tuple(args.s_range))
    axes = grid_axes(features, args.grid, args.grid_angle)
    n = grid_size(axes)
    y = evaluate_grid(pol, features, axes, args.batch)
    timings["grid_eval_s"] = round(time.time() - t0, 2)
    print("grid: %s points (%s), policy evaluated in %.1f s" % (
        n, " x ".join(str(len(a)) for a in axes), timings["grid_eval_s"]))

    t1 = time.time()
    rng = np.random.default_rng(args.seed)
    if n >= args.fit_samples + args.heldout_samples:
        n_fit, n_val = args.fit_samples, args.heldout_samples
    else:  # small grid: fit on four fifths, hold out one fifth
        n_val = max(1, n // 5)
        n_fit = n - n_val
    perm = rng.permutation(n)
    fit_idx, val_idx = np.sort(perm[:n_fit]), np.sort(perm[n_fit:n_fit + n_val])
    del perm

    def phys_at(idx):
        out = np.empty((len(idx), len(features)))
        for s in range(0, len(idx), args.batch):
            sub = idx[s:s + args.batch]
            ii = np.unravel_index(sub, tuple(len(a) for a in axes))
            for j, (f, a) in enumerate(zip(features, axes)):
                out[s:s + len(sub), j] = np.degrees(a[ii[j]]) if f.kind == "angle" else a[ii[j]] * f.scale
        return out

    X_fit, y_fit = phys_at(fit_idx), y[fit_idx].astype(np.float64)
    X_val, y_val = phys_at(val_idx), y[val_idx].astype(np.float64)
    shuffle = rng.permutation(len(X_fit))  # the pruning path uses the first path_samples of these
    X_fit, y_fit = X_fit[shuffle], y_fit[shuffle]
    tree, prune_rows, chosen = select_alpha(X_fit, y_fit, X_val, y_val, args.path_samples,
                                            args.n_alphas, args.tolerance, args.seed, args.min_samples_leaf)
    timings["fit_and_prune_s"] = round(time.time() - t1, 2)
    print("tree: %d candidate ccp_alpha fitted on %d points, held out %d; chosen alpha %.3g -> "
          "%d leaves, depth %d (%.1f s)" % (len(prune_rows), n_fit, n_val, prune_rows[chosen]["ccp_alpha"],
                                            tree.get_n_leaves(), tree.get_depth(), timings["fit_and_prune_s"]))

    t2 = time.time()
    fid = {"grid": grid_fidelity(tree, features, axes, pol.n, y, args.batch)}
    if args.trace:
        cols = read_trace(args.trace)
        obs, _ = trace_observations(cols, pol.agent)
        obs = obs[~np.isnan(obs).any(axis=1)]
        fid["trace"] = fidelity(pol.actions(obs), tree.predict(obs_to_phys(features, obs)))
        fid["trace"]["file"] = os.path.abspath(args.trace)
        fid["trace"]["episodes"] = len(set(int(e) for e in cols["episode"]))
        lo, hi = obs.min(axis=0), obs.max(axis=0)
        fid["trace"]["observation_range"] = {nm: [float(a), float(b)]
                                             for nm, a, b in zip(OBS_NAMES[pol.agent], lo, hi)}
    timings["fidelity_s"] = round(time.time() - t2, 2)
    for k, v in fid.items():
        print("fidelity on %s: R^2 %.4f, mean |action error| %.4f (%d points)" % (k, v["r2"], v["mae"], v["n"]))

    t3 = time.time()
    os.makedirs(args.out, exist_ok=True)
    names = [f.label for f in features]
    rules = strongest_rules(tree, features, pol)
    text = export_text(tree, feature_names=names, decimals=3, max_depth=max(1, tree.get_depth()))
    with open(os.path.join(args.out, "tree.txt"), "w") as fh:
        fh.write(text)
    dot = export_graphviz(tree, out_file=None, feature_names=names, filled=True, rounded=True,
                          impurity=False, proportion=True, precision=3)
    with open(os.path.join(args.out, "tree.dot"), "w") as fh:
        fh.write(recolour_dot(dot, tree, plt.get_cmap("coolwarm")))
    plot_tree_png(os.path.join(args.out, "tree.png"), tree, features, args.plot_depth,
                  "%s policy: pruned regression tree (first %d levels of depth %d, %d leaves); "
                  "colour = action" % (pol.agent, min(args.plot_depth, tree.get_depth()),
                                       tree.get_depth(), tree.get_n_leaves()))
    with open(os.path.join(args.out, "pruning.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(prune_rows[0].keys()))
        w.writeheader()
        w.writerows(prune_rows)
    lines = []
    for side, sign in (("left", "max"), ("right", "min")):
        r = rules[side][0]
        lines.append("strongest %s turn (%s action): a ~ %+.3f  [%.1f%% of the fitted grid points, leaf %d, depth %d]"
                     % (side, sign, r["action"], 100 * r["share_of_fit_points"], r["leaf"], r["depth"]))
        lines.append("  IF " + r["text"])
    with open(os.path.join(args.out, "rules.txt"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    timings["write_s"] = round(time.time() - t3, 2)
    timings["total_s"] = round(time.time() - t0, 2)
    summary = {
        "policy": os.path.abspath(args.policy), "agent": pol.agent, "meta_json": pol.meta is not None,
        "env": pol.env,
        "grid": {"points": n, "shape": [len(a) for a in axes],
                 "features": [{"name": f.label, "observation_entries":
                               [f.idx] if f.kind == "linear" else [f.idx, f.idx2],
                               "min": float(np.degrees(a.min())) if f.kind == "angle" else float(a.min() * f.scale),
                               "max": float(np.degrees(a.max())) if f.kind == "angle" else float(a.max() * f.scale),
                               "observation_min": None if f.kind == "angle" else float(a.min()),
                               "observation_max": None if f.kind == "angle" else float(a.max())}
                              for f, a in zip(features, axes)],
                 "action_mean": float(y.mean()), "action_std": float(y.std())},
        "fit": {"fit_points": n_fit, "heldout_points": n_val, "path_points": min(n_fit, args.path_samples),
                "tolerance_r2": args.tolerance, "min_samples_leaf": args.min_samples_leaf,
                "chosen": prune_rows[chosen], "candidates": prune_rows},
        "tree": {"leaves": int(tree.get_n_leaves()), "depth": int(tree.get_depth()),
                 "nodes": int(tree.tree_.node_count),
                 "feature_importance": {nm: float(v) for nm, v in zip(names, tree.feature_importances_)},
                 "root_split": names[tree.tree_.feature[0]] if tree.tree_.node_count > 1 else None},
        "fidelity": fid, "rules": rules, "timings": timings,
    }
    with open(os.path.join(args.out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    print("\n".join(lines))
    print("wrote tree.txt, tree.dot, tree.png, rules.txt, pruning.csv, summary.json to %s (total %.1f s)"
          % (args.out, timings["total_s"]))
    return summary


def main(argv=None):
    p = cli_common.Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--policy", required=True, help="exported TorchScript policy (docs/model.md, export/)")
    common.add_argument("--agent", choices=["observer", "target"],
                        help="needed only if the file has no meta.json and takes both 6 and 4 inputs")
    common.add_argument("--out", required=True, help="output directory")
    common.add_argument("--threads", type=cli_common.positive_int, default=1, help="torch threads (default 1)")
    s = sub.add_parser("saliency", parents=[common], help="gradient of the action mean along an episode")
    s.add_argument("--trace", required=True, help="trace CSV of cotrain rollout --trace (docs/model.md)")
    s.add_argument("--episode", type=cli_common.count, default=0)
    s.add_argument("--steps", help="only steps START <= t < END of the episode, as START:END (default all)")
    t = sub.add_parser("tree", parents=[common], help="pruned regression tree of the policy on a grid")
    t.add_argument("--grid", type=int, default=21, help="points per dimension (default 21)")
    t.add_argument("--grid-angle", type=int, default=None, help="points on the angle axis (default --grid)")
    t.add_argument("--trace", help="trace CSV: fidelity also on the observations visited there")
    t.add_argument("--kappa-min", type=float, default=0.0, help="lower end of the kappa axis (default 0)")
    t.add_argument("--s-range", type=float, nargs=2, default=[0.0, 1.0], metavar=("LO", "HI"),
                   help="range of S/S_max on the grid (default 0 1)")
    t.add_argument("--batch", type=cli_common.positive_int, default=65536, help="grid points per policy call")
    t.add_argument("--fit-samples", type=cli_common.positive_int, default=60000, help="grid points the tree is fitted on")
    t.add_argument("--heldout-samples", type=cli_common.positive_int, default=100000, help="held-out grid points for alpha")
    t.add_argument("--path-samples", type=cli_common.positive_int, default=20000, help="points for the pruning path")
    t.add_argument("--n-alphas", type=cli_common.positive_int, default=20, help="candidate ccp_alpha values")
    t.add_argument("--tolerance", type=float, default=0.01,
                   help="accepted loss of held-out R^2 against the best candidate (default 0.01)")
    t.add_argument("--min-samples-leaf", type=cli_common.positive_int, default=5)
    t.add_argument("--plot-depth", type=cli_common.positive_int, default=3, help="levels drawn in tree.png (default 3)")
    t.add_argument("--seed", type=cli_common.count, default=0)
    args = p.parse_args(argv)
    if args.cmd == "tree" and (args.grid < 2 or (args.grid_angle is not None and args.grid_angle < 2)):
        p.error("--grid and --grid-angle need at least 2 points")
    if torch is None:
        _import_numeric()
    torch.set_num_threads(max(1, args.threads))
    if args.cmd == "saliency":
        return cmd_saliency(args)
    return cmd_tree(args)


if __name__ == "__main__":
    cli_common.run(lambda: main() and 0)  # main() returns what it wrote, not an exit status
