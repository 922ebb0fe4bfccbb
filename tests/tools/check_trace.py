#!/usr/bin/python3
"""Independent check of a `cotrain rollout --trace` CSV against SPEC sections 3-5 and 9.

Re-implements the equations with numpy (no code shared with the C++ project) and checks every row
against its predecessor: kinematics from the recorded actions, the EKF predict and update with the
recorded measurement, the FOV rule, dt_z and kappa, entropy, both observations, rewards and flags.
Usage: check_trace.py TRACE.csv   (exit 0 when consistent, 1 with a list of violations otherwise)
"""
import csv
import math
import sys

import numpy as np

COLUMNS = ("episode,t,obs_x,obs_y,obs_phi,obs_omega,tgt_x,tgt_y,tgt_phi,tgt_omega,measured,z_range,"
           "z_bearing,est_px,est_py,est_vx,est_vy,p00,p01,p02,p03,p11,p12,p13,p22,p23,p33,entropy,"
           "kappa,o_obs0,o_obs1,o_obs2,o_obs3,o_obs4,o_obs5,o_tgt0,o_tgt1,o_tgt2,o_tgt3,r_obs,r_tgt,"
           "terminated,truncated,a_obs,a_tgt").split(",")

# SPEC section 2 defaults.
ALPHA, SD, SB, K, SMAX, DMAX, T, DT, SA = 1.4, 40.0, 0.005, 1.05, 50.0, 5000.0, 600, 2.0, 2.0
OBS_W, OBS_V, TGT_W, TGT_V = (-0.25, 0.25), 50.0, (-0.75, 0.75), 20.0
REL = 1e-6

errors = []


def wrap(a):
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi


def close(name, row, got, want, scale=1.0):
    if not math.isfinite(got) or abs(got - want) > REL * max(abs(want), scale) + 1e-9:
        errors.append(f"episode {row['episode']} t {row['t']}: {name} = {got!r}, expected {want!r}")


def angle_close(name, row, got, want):
    close(name, row, wrap(got - want), 0.0, 1.0)


def f(row, key):
    return float(row[key])


def cov(row):
    p = [f(row, k) for k in ("p00", "p01", "p02", "p03", "p11", "p12", "p13", "p22", "p23", "p33")]
    return np.array([[p[0], p[1], p[2], p[3]], [p[1], p[4], p[5], p[6]],
                     [p[2], p[5], p[7], p[8]], [p[3], p[6], p[8], p[9]]])


def est(row):
    return np.array([f(row, k) for k in ("est_px", "est_py", "est_vx", "est_vy")])


def check_state(row, dtz):
    """Checks what row t says about itself (SPEC 4 entropy, 5 observations and rewards)."""
    ox, oy, ophi, ow = (f(row, k) for k in ("obs_x", "obs_y", "obs_phi", "obs_omega"))
    tx, ty, tphi, tw = (f(row, k) for k in ("tgt_x", "tgt_y", "tgt_phi", "tgt_omega"))
    P = cov(row)
    x = est(row)
    S = 0.5 * math.log(np.linalg.det(2 * math.pi * math.e * P))
    close("entropy", row, f(row, "entropy"), S, 1.0)
    close("kappa", row, f(row, "kappa"), K ** (-dtz))
    d = math.hypot(tx - ox, ty - oy)
    dtil = math.hypot(x[0] - ox, x[1] - oy)
    th_til = math.atan2(x[1] - oy, x[0] - ox) - ophi
    th_o = math.atan2(oy - ty, ox - tx) - tphi
    clip = lambda v: max(-1.0, min(1.0, v))
    want_o = [ow / OBS_W[1], K ** (-dtz), dtil / DMAX, math.sin(th_til), math.cos(th_til), S / SMAX]
    want_t = [tw / TGT_W[1], d / DMAX, math.sin(th_o), math.cos(th_o)]
    for i, w in enumerate(want_o):
        close(f"o_obs{i}", row, f(row, f"o_obs{i}"), clip(w), 1.0)
    for i, w in enumerate(want_t):
        close(f"o_tgt{i}", row, f(row, f"o_tgt{i}"), clip(w), 1.0)
    r = 1.0 - min(S, SMAX) / SMAX
    close("r_obs", row, f(row, "r_obs"), r, 1.0)
    close("r_tgt", row, f(row, "r_tgt"), -r, 1.0)
    bearing = wrap(math.atan2(ty - oy, tx - ox) - ophi)
    measured = row["measured"] == "1"
    if measured != (abs(bearing) < ALPHA / 2):
        errors.append(f"episode {row['episode']} t {row['t']}: measured={row['measured']} but "
                      f"the true bearing is {bearing}")
    if measured:
        if abs(f(row, "z_range") - d) > 8 * SD or abs(wrap(f(row, "z_bearing") - bearing)) > 8 * SB:
            errors.append(f"episode {row['episode']} t {row['t']}: measurement far from truth")
    elif row["z_range"] != "" or row["z_bearing"] != "":
        errors.append(f"episode {row['episode']} t {row['t']}: z given without a measurement")
    term = d > DMAX or dtil > DMAX
    t = int(row["t"])
    if t > 0:
        if (row["terminated"] == "1") != term:
            errors.append(f"episode {row['episode']} t {t}: terminated flag {row['terminated']}")
        if (row["truncated"] == "1") != (not term and t == T):
            errors.append(f"episode {row['episode']} t {t}: truncated flag {row['truncated']}")
    return row["terminated"] == "1" or row["truncated"] == "1"


def check_transition(prev, row):
    """Checks row t against row t-1 (SPEC 3 kinematics, SPEC 4 EKF)."""
    ao, at = f(prev, "a_obs"), f(prev, "a_tgt")
    if not (-1 <= ao <= 1 and -1 <= at <= 1):
        errors.append(f"episode {prev['episode']} t {prev['t']}: action outside [-1, 1]")
    for who, (wmin, wmax), v, a in (("obs", OBS_W, OBS_V, ao), ("tgt", TGT_W, TGT_V, at)):
        w = wmin + (a + 1) / 2 * (wmax - wmin)
        phi0 = f(prev, f"{who}_phi")
        close(f"{who}_x", row, f(row, f"{who}_x"), f(prev, f"{who}_x") + DT * v * math.cos(phi0), 1e3)
        close(f"{who}_y", row, f(row, f"{who}_y"), f(prev, f"{who}_y") + DT * v * math.sin(phi0), 1e3)
        angle_close(f"{who}_phi", row, f(row, f"{who}_phi"), phi0 + DT * w)
        close(f"{who}_omega", row, f(row, f"{who}_omega"), w, 1.0)
    F = np.eye(4)
    F[0, 2] = F[1, 3] = DT
    G = np.array([[DT ** 4 / 4, 0, DT ** 3 / 2, 0], [0, DT ** 4 / 4, 0, DT ** 3 / 2],
                  [DT ** 3 / 2, 0, DT ** 2, 0], [0, DT ** 3 / 2, 0, DT ** 2]])
    x = F @ est(prev)
    P = F @ cov(prev) @ F.T + SA ** 2 * G
    if row["measured"] == "1":
        ox, oy, ophi = f(row, "obs_x"), f(row, "obs_y"), f(row, "obs_phi")
        dx, dy = x[0] - ox, x[1] - oy
        r = math.hypot(dx, dy)
        h = np.array([r, wrap(math.atan2(dy, dx) - ophi)])
        H = np.array([[dx / r, dy / r, 0, 0], [-dy / r ** 2, dx / r ** 2, 0, 0]])
        R = np.diag([SD ** 2, SB ** 2])
        y = np.array([f(row, "z_range"), f(row, "z_bearing")]) - h
        y[1] = wrap(y[1])
        Sm = H @ P @ H.T + R
        Kg = P @ H.T @ np.linalg.inv(Sm)
        x = x + Kg @ y
        IKH = np.eye(4) - Kg @ H
        P = IKH @ P @ IKH.T + Kg @ R @ Kg.T
    got_x, got_P = est(row), cov(row)
    for i in range(4):
        close(f"est[{i}]", row, got_x[i], x[i], 1e3)
    scale = max(1.0, float(np.abs(P).max()))
    for i in range(4):
        for j in range(i, 4):
            close(f"P[{i}{j}]", row, got_P[i, j], P[i, j], scale)


def main(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames != COLUMNS:
            print(f"{path}: header differs from SPEC 9:\n{reader.fieldnames}")
            return 1
        rows = list(reader)
    if not rows:
        print(f"{path}: no rows")
        return 1
    prev, dtz, episodes = None, 0, 0
    for row in rows:
        if len(row) != len(COLUMNS) or None in row.values():
            errors.append(f"row {row.get('episode')},{row.get('t')}: wrong number of fields")
            continue
        t = int(row["t"])
        if t == 0:
            episodes += 1
            if prev is not None and prev["a_obs"] != "":
                errors.append(f"episode {prev['episode']}: last row has actions")
            for k in ("tgt_x", "tgt_y", "tgt_omega", "obs_omega"):
                close(k, row, f(row, k), 0.0)
            d0 = math.hypot(f(row, "obs_x"), f(row, "obs_y"))
            if not 1000.0 <= d0 <= 3000.0:
                errors.append(f"episode {row['episode']}: initial range {d0}")
            dtz = 0
        else:
            if prev is None or int(prev["t"]) != t - 1 or prev["episode"] != row["episode"]:
                errors.append(f"episode {row['episode']} t {t}: rows out of order")
                prev = row
                continue
            dtz = 0 if row["measured"] == "1" else dtz + 1
            check_transition(prev, row)
        done = check_state(row, dtz)
        if done != (row["a_obs"] == ""):
            errors.append(f"episode {row['episode']} t {t}: done={done} but actions "
                          f"'{row['a_obs']}','{row['a_tgt']}'")
        prev = row
        if len(errors) > 20:
            break
    if errors:
        print(f"{path}: {len(errors)} violations of SPEC 3-5:")
        for e in errors[:20]:
            print("  " + e)
        return 1
    print(f"{path}: {len(rows)} rows in {episodes} episodes consistent with SPEC 3-5")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
