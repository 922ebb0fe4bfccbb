"""Tests of scripts/explain.py on synthetic TorchScript policies (run: /usr/bin/python3 -m unittest)."""
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import torch  # noqa: E402

torch.set_num_threads(1)
import explain  # noqa: E402
import explain_policies as P  # noqa: E402

TRACE_HEADER = ("episode,t,obs_x,obs_y,obs_phi,obs_omega,tgt_x,tgt_y,tgt_phi,tgt_omega,measured,z_range,"
                "z_bearing,est_px,est_py,est_vx,est_vy,p00,p01,p02,p03,p11,p12,p13,p22,p23,p33,entropy,"
                "kappa,o_obs0,o_obs1,o_obs2,o_obs3,o_obs4,o_obs5,o_tgt0,o_tgt1,o_tgt2,o_tgt3,r_obs,r_tgt,"
                "terminated,truncated,a_obs,a_tgt").split(",")


def write_trace(path, episodes=2, steps=25, seed=0):
    """A small trace with the SPEC 9 header; observations random but inside their ranges."""
    rng = np.random.default_rng(seed)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRACE_HEADER)
        for ep in range(episodes):
            for t in range(steps):
                row = {c: "0" for c in TRACE_HEADER}
                th, tho = rng.uniform(-math.pi, math.pi, 2)
                row.update({"episode": ep, "t": t, "obs_x": 1000 + 50 * t, "obs_y": 30 * t,
                            "tgt_x": 20 * t, "tgt_y": -5 * t, "est_px": 20 * t + 10, "est_py": -5 * t - 8,
                            "measured": int(rng.random() < 0.5), "kappa": 1.0})
                obs = [rng.uniform(-1, 1), 1.05 ** -rng.integers(0, 30), rng.uniform(0.1, 0.6),
                       math.sin(th), math.cos(th), rng.uniform(0.2, 0.8)]
                tgt = [rng.uniform(-1, 1), rng.uniform(0.1, 0.6), math.sin(tho), math.cos(tho)]
                for i, v in enumerate(obs):
                    row["o_obs%d" % i] = repr(float(v))
                for i, v in enumerate(tgt):
                    row["o_tgt%d" % i] = repr(float(v))
                last = t == steps - 1
                row["a_obs"] = "" if last else "0.5"
                row["a_tgt"] = "" if last else "-0.5"
                row["z_range"] = "" if row["measured"] == 0 else "1000"
                row["z_bearing"] = "" if row["measured"] == 0 else "0.1"
                w.writerow([row[c] for c in TRACE_HEADER])
    return path


def tree_args(policy, out, grid, **kw):
    argv = ["tree", "--policy", policy, "--out", out, "--grid", str(grid)]
    for k, v in kw.items():
        argv += ["--" + k.replace("_", "-"), str(v)]
    return argv


class TmpCase(unittest.TestCase):
    def setUp(self):
        self._tmp = tempfile.TemporaryDirectory()
        self.tmp = self._tmp.name

    def tearDown(self):
        self._tmp.cleanup()


class GridTest(TmpCase):
    def test_sizes_follow_the_formula(self):
        obs_pol = explain.Policy(P.save(P.Linear([0.1] * 6), os.path.join(self.tmp, "o.pt"), "observer"))
        tgt_pol = explain.Policy(P.save(P.Linear([0.1] * 4), os.path.join(self.tmp, "t.pt"), "target"))
        fo, ft = explain.features_for(obs_pol), explain.features_for(tgt_pol)
        self.assertEqual([f.key for f in fo], ["omega", "kappa", "d", "theta", "S"])
        self.assertEqual([f.key for f in ft], ["omega", "d", "theta"])
        for g in (2, 3, 5, 7):
            self.assertEqual(explain.grid_size(explain.grid_axes(fo, g)), g ** 5)
            self.assertEqual(explain.grid_size(explain.grid_axes(ft, g)), g ** 3)
            self.assertEqual(explain.grid_size(explain.grid_axes(fo, g, 11)), g ** 4 * 11)
        # The paper's grid, counted without evaluating it.
        self.assertEqual(explain.grid_size(explain.grid_axes(fo, 21)), 21 ** 5)
        self.assertEqual(explain.grid_size(explain.grid_axes(fo, 21)), 4084101)
        self.assertEqual(explain.grid_size(explain.grid_axes(ft, 21)), 9261)

    def test_ranges_and_points(self):
        pol = explain.Policy(P.save(P.Linear([0.1] * 6), os.path.join(self.tmp, "o.pt"), "observer"))
        feats = explain.features_for(pol)
        g = 5
        axes = explain.grid_axes(feats, g)
        n = explain.grid_size(axes)
        obs, phys = explain.grid_points(feats, axes, 6, 0, n)
        self.assertEqual(obs.shape, (g ** 5, 6))
        self.assertEqual(len(np.unique(obs, axis=0)), g ** 5)  # all points distinct
        np.testing.assert_allclose([obs[:, 0].min(), obs[:, 0].max()], [-1, 1])          # omega/omega_max
        np.testing.assert_allclose([obs[:, 1].min(), obs[:, 1].max()], [0, 1])           # kappa
        np.testing.assert_allclose([obs[:, 2].min(), obs[:, 2].max()], [0, 1])           # d_tilde/d_max
        np.testing.assert_allclose([obs[:, 5].min(), obs[:, 5].max()], [0, 1])           # S/S_max
        np.testing.assert_allclose(obs[:, 3] ** 2 + obs[:, 4] ** 2, 1, atol=1e-6)        # sin^2 + cos^2
        theta = np.unique(np.round(np.arctan2(obs[:, 3], obs[:, 4]), 5))
        self.assertEqual(len(theta), g)
        np.testing.assert_allclose(theta, 2 * np.pi * (np.arange(g) - 2) / g, atol=1e-5)
        self.assertTrue(np.all(np.abs(theta) < np.pi))
        np.testing.assert_allclose(np.diff(theta), 2 * np.pi / g, atol=1e-5)            # uniform on circle
        # physical units: rad/s, kappa, metres, degrees, nats
        np.testing.assert_allclose([phys[:, 0].min(), phys[:, 0].max()], [-0.25, 0.25])
        np.testing.assert_allclose([phys[:, 2].min(), phys[:, 2].max()], [0, 5000])
        np.testing.assert_allclose([phys[:, 3].min(), phys[:, 3].max()], [-144, 144], atol=1e-6)
        np.testing.assert_allclose([phys[:, 4].min(), phys[:, 4].max()], [0, 50])
        np.testing.assert_allclose(explain.obs_to_phys(feats, obs), phys, atol=1e-4)
        # batched generation equals one-shot generation
        o2, p2 = explain.grid_points(feats, axes, 6, 100, 200)
        np.testing.assert_array_equal(o2, obs[100:200])
        # kappa lower end is configurable: [k^-50, 1]
        axes50 = explain.grid_axes(explain.features_for(pol, kappa_min=1.05 ** -50), 3)
        np.testing.assert_allclose(axes50[1], [1.05 ** -50, (1 + 1.05 ** -50) / 2, 1])


class DimensionTest(TmpCase):
    def test_agent_from_meta_or_probing(self):
        self.assertEqual(explain.Policy(P.save(P.Mlp(6), os.path.join(self.tmp, "a.pt"), "observer")).agent,
                         "observer")
        p = explain.Policy(P.save(P.Mlp(4), os.path.join(self.tmp, "b.pt")))  # no meta.json: probe
        self.assertIsNone(p.meta)
        self.assertEqual((p.agent, p.n), ("target", 4))
        p = explain.Policy(P.save(P.Mlp(6), os.path.join(self.tmp, "c.pt")))
        self.assertEqual((p.agent, p.n), ("observer", 6))
        with self.assertRaises(SystemExit):  # --agent contradicts the module
            explain.Policy(os.path.join(self.tmp, "c.pt"), "target")
        # ThetaRule indexes columns 3 and 4 only: accepts 6 but not 4, so probing decides.
        p = explain.Policy(P.save(P.ThetaRule(), os.path.join(self.tmp, "d.pt")))
        self.assertEqual(p.agent, "observer")


    def test_env_parameters_from_meta(self):
        m = P.meta("observer")
        m["env"].update({"d_max": 8000.0, "kappa_base": 1.1, "entropy_max": 40.0})
        m["env"]["observer"]["omega_max"] = 0.5
        path = os.path.join(self.tmp, "e.pt")
        torch.jit.save(torch.jit.script(P.Mlp(6)), path, _extra_files={"meta.json": json.dumps(m)})
        pol = explain.Policy(path)
        feats = explain.features_for(pol)
        axes = explain.grid_axes(feats, 3)
        _, phys = explain.grid_points(feats, axes, 6, 0, explain.grid_size(axes))
        np.testing.assert_allclose(phys.max(axis=0)[[0, 2, 4]], [0.5, 8000.0, 40.0])
        text = explain.describe_interval(feats[1], None, 0.5, pol)
        self.assertIn("steps since last measurement >= %.1f" % (math.log(2) / math.log(1.1)), text)


class SaliencyTest(TmpCase):
    def test_linear_policy_saliency_is_its_weights(self):
        w = [0.5, -2.0, 0.25, 1.0, -0.1, 0.8]
        pol = explain.Policy(P.save(P.Linear(w), os.path.join(self.tmp, "lin.pt"), "observer"))
        obs = np.random.default_rng(1).uniform(-1, 1, (17, 6)).astype(np.float32)
        means, grads = pol.mean_gradients(obs)
        np.testing.assert_allclose(grads, np.tile(w, (17, 1)), rtol=1e-6)
        np.testing.assert_allclose(means, obs.astype(np.float64) @ np.array(w) + 0.1, atol=1e-5)
        sal = explain.normalise_saliency(grads)
        np.testing.assert_allclose(sal, np.tile(np.abs(w) / 2.0, (17, 1)), rtol=1e-6)
        self.assertTrue(np.all(sal.max(axis=1) == 1.0))

    def test_saliency_csv_of_linear_target_policy(self):
        w = [0.3, -0.6, 0.0, 1.2]
        path = P.save(P.Linear(w, b=0.0), os.path.join(self.tmp, "lin_t.pt"))  # no meta: probed as target
        trace = write_trace(os.path.join(self.tmp, "t.csv"))
        out = os.path.join(self.tmp, "sal")
        summary = explain.main(["saliency", "--policy", path, "--trace", trace, "--episode", "1", "--out", out])
        self.assertEqual(summary["agent"], "target")
        self.assertEqual(summary["steps"], 25)
        with open(os.path.join(out, "saliency.csv")) as fh:
            rows = list(csv.DictReader(fh))
        self.assertEqual(len(rows), 25)
        self.assertTrue(all(r["episode"] == "1" for r in rows))
        for r in rows:
            np.testing.assert_allclose([float(r["grad_" + n]) for n in explain.OBS_NAMES["target"]], w, rtol=1e-6)
            np.testing.assert_allclose([float(r["sal_" + n]) for n in explain.OBS_NAMES["target"]],
                                       np.abs(w) / 1.2, atol=1e-6)
        self.assertEqual(summary["ranking"][0], "cos_theta_O")
        part = explain.main(["saliency", "--policy", path, "--trace", trace, "--episode", "1", "--steps", "5:15",
                             "--out", os.path.join(self.tmp, "sal2")])
        self.assertEqual(part["steps"], 10)
        with open(os.path.join(self.tmp, "sal2", "saliency.csv")) as fh:
            self.assertEqual([int(r["t"]) for r in csv.DictReader(fh)], list(range(5, 15)))


class TreeTest(TmpCase):
    def test_known_theta_rule_is_found(self):
        path = P.save(P.ThetaRule(0.3), os.path.join(self.tmp, "rule.pt"), "observer")
        out = os.path.join(self.tmp, "tree")
        ga = 73  # angle spacing 360/73 = 4.9 deg
        s = explain.main(tree_args(path, out, 3, grid_angle=ga))
        self.assertEqual(s["grid"]["points"], 3 ** 4 * ga)
        tree = s["tree"]
        self.assertEqual(tree["root_split"], "theta_tilde [deg]")
        self.assertEqual(tree["leaves"], 2)
        self.assertGreater(s["fidelity"]["grid"]["r2"], 0.999)
        self.assertLess(s["fidelity"]["grid"]["mae"], 1e-6)
        right, left = s["rules"]["right"][0], s["rules"]["left"][0]
        self.assertAlmostEqual(right["action"], -1.0)
        self.assertAlmostEqual(left["action"], 1.0)
        lo, hi = right["bounds"]["theta_tilde [deg]"]
        self.assertIsNone(lo)
        self.assertLess(abs(hi - math.degrees(0.3)), 360 / ga)  # within one grid step of 17.2 deg
        self.assertIn("theta_tilde <= %.1f°" % hi, right["text"])
        left_lo = left["bounds"]["theta_tilde [deg]"][0]
        self.assertAlmostEqual(left_lo, hi)
        self.assertIn("theta_tilde > %.1f°" % left_lo, left["text"])
        with open(os.path.join(out, "rules.txt")) as fh:
            rules = fh.read()
        self.assertIn("theta_tilde <= %.1f°" % hi, rules)
        with open(os.path.join(out, "tree.txt")) as fh:
            self.assertIn("theta_tilde [deg] <=", fh.read())

    def test_kappa_rule_in_steps_since_measurement(self):
        class KappaRule(torch.nn.Module):
            @torch.jit.export
            def distribution(self, obs: torch.Tensor):
                k = obs[:, 1:2]
                mean = torch.where(k <= 0.72, -torch.ones_like(k), 0.5 * torch.ones_like(k))
                return mean, torch.zeros_like(mean)

            def forward(self, obs: torch.Tensor):
                return torch.clamp(self.distribution(obs)[0], -1.0, 1.0)
        pol = explain.Policy(P.save(KappaRule(), os.path.join(self.tmp, "k.pt"), "observer"))
        feats = explain.features_for(pol)
        axes = explain.grid_axes(feats, 3)
        axes[1] = np.linspace(0, 1, 51)  # fine kappa axis (spacing 0.02), coarse elsewhere
        y = explain.evaluate_grid(pol, feats, axes, 1000)
        _, X = explain.grid_points(feats, axes, 6, 0, len(y))
        tree, rows, chosen = explain.select_alpha(X[::2], y[::2], X[1::2], y[1::2], 1000, 10, 0.01, 0, 1)
        s = {"rules": explain.strongest_rules(tree, feats, pol)}
        right = s["rules"]["right"][0]
        lo, hi = right["bounds"]["kappa"]
        self.assertLess(abs(hi - 0.72), 0.021)
        steps = -math.log(hi) / math.log(1.05)
        self.assertIn("kappa <= %.3f" % hi, right["text"])
        self.assertIn("steps since last measurement >= %.1f" % steps, right["text"])
        self.assertAlmostEqual(s["rules"]["left"][0]["action"], 0.5)

    def test_target_tree_and_trace_fidelity(self):
        path = P.save(P.Mlp(4, seed=3), os.path.join(self.tmp, "tgt.pt"))  # no meta.json
        trace = write_trace(os.path.join(self.tmp, "t.csv"))
        s = explain.main(tree_args(path, os.path.join(self.tmp, "tt"), 9, trace=trace))
        self.assertEqual(s["agent"], "target")
        self.assertEqual(s["grid"]["points"], 9 ** 3)
        self.assertEqual(s["fidelity"]["trace"]["n"], 50)
        self.assertEqual(s["fidelity"]["grid"]["n"], 9 ** 3)
        for part in ("grid", "trace"):
            self.assertLessEqual(s["fidelity"][part]["r2"], 1.0)
            self.assertGreaterEqual(s["fidelity"][part]["mae"], 0.0)
        self.assertEqual(sum(r["chosen"] for r in s["fit"]["candidates"]), 1)


class CliTest(TmpCase):
    def run_cli(self, *argv):
        p = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "scripts", "explain.py")] + list(argv),
                           cwd=ROOT, capture_output=True, text=True, timeout=120,
                           env=dict(os.environ, MPLBACKEND="Agg"))
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        return p.stdout

    def test_end_to_end_writes_files(self):
        policy = P.save(P.Mlp(6, seed=2), os.path.join(self.tmp, "observer.pt"), "observer")
        trace = write_trace(os.path.join(self.tmp, "t.csv"))
        sal = os.path.join(self.tmp, "sal")
        out = self.run_cli("saliency", "--policy", policy, "--trace", trace, "--episode", "0", "--out", sal)
        self.assertIn("saliency: observer", out)
        for f in ("saliency.csv", "saliency.png", "saliency.json"):
            self.assertGreater(os.path.getsize(os.path.join(sal, f)), 0, f)
        with open(os.path.join(sal, "saliency.png"), "rb") as fh:
            self.assertEqual(fh.read(8), b"\x89PNG\r\n\x1a\n")
        tr = os.path.join(self.tmp, "tree")
        out = self.run_cli("tree", "--policy", policy, "--grid", "5", "--trace", trace, "--out", tr)
        self.assertIn("fidelity on grid", out)
        self.assertIn("fidelity on trace", out)
        for f in ("tree.txt", "tree.dot", "tree.png", "rules.txt", "pruning.csv", "summary.json"):
            self.assertGreater(os.path.getsize(os.path.join(tr, f)), 0, f)
        with open(os.path.join(tr, "tree.dot")) as fh:
            dot = fh.read()
        self.assertTrue(dot.startswith("digraph Tree"))
        self.assertIn("fillcolor=", dot)
        with open(os.path.join(tr, "summary.json")) as fh:
            s = json.load(fh)
        self.assertEqual(s["grid"]["points"], 5 ** 5)
        with open(os.path.join(tr, "rules.txt")) as fh:
            rules = fh.read()
        self.assertIn("strongest left turn", rules)
        self.assertIn("strongest right turn", rules)

    def test_bad_episode_is_refused(self):
        policy = P.save(P.Mlp(6), os.path.join(self.tmp, "observer.pt"), "observer")
        trace = write_trace(os.path.join(self.tmp, "t.csv"))
        p = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "scripts", "explain.py"), "saliency",
                            "--policy", policy, "--trace", trace, "--episode", "7", "--out", self.tmp],
                           capture_output=True, text=True, timeout=120)
        self.assertNotEqual(p.returncode, 0)
        self.assertIn("episode 7", p.stderr)


if __name__ == "__main__":
    unittest.main()
