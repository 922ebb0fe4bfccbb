#!/usr/bin/python3
"""The examples of docs/using-policies.md load a fresh export and act as cotrain does.

Trains a tiny run (`cotrain train-local`, a few hundred env steps), plays two episodes with the
run's checkpoint (`cotrain rollout --observer ckpt:RUN --target ckpt:RUN --trace`: cotrain's own
forward pass), then feeds every traced observation of each agent to examples/load_policy.py
(torch.jit.load) and to build/bin/load_policy (torch::jit::load) on RUN/export/{observer,target}.pt.
Both must print one finite action in [-1, 1] per observation, agree with each other to 1e-6 and
with the trace's action to 1e-5; both must refuse the other agent's file under --expect-agent
(exit 2, one line). Exits 77 (skipped) when Debian's python3-torch is missing.

Run from the repository root: /usr/bin/python3 tests/examples/test_load_policy.py
(COTRAIN_BIN: the directory holding cotrain and load_policy; default build/bin).
"""
import csv
import math
import os
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "tests", "testing"))
from tiny_config import tiny_config  # noqa: E402
BIN = os.path.abspath(os.environ.get("COTRAIN_BIN", os.path.join(ROOT, "build", "bin")))
PY_EXAMPLE = os.path.join(ROOT, "examples", "load_policy.py")

TINY_CONFIG = tiny_config(checkpoint_every=2)

OBS_COLUMNS = {"observer": ["o_obs%d" % i for i in range(6)],
               "target": ["o_tgt%d" % i for i in range(4)]}
ACTION_COLUMN = {"observer": "a_obs", "target": "a_tgt"}


def run(argv, stdin=None):
    return subprocess.run(argv, input=stdin, capture_output=True, text=True, timeout=300)


class LoadPolicyExamplesTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        d = cls.tmp.name
        cfg = os.path.join(d, "tiny.yaml")
        with open(cfg, "w") as f:
            f.write(TINY_CONFIG)
        cls.run_dir = os.path.join(d, "run")
        p = run([os.path.join(BIN, "cotrain"), "train-local", "--config", cfg, "--steps", "512",
                 "--seed", "1", "--run-dir", cls.run_dir])
        assert p.returncode == 0, "train-local failed:\n" + p.stdout + p.stderr
        trace = os.path.join(d, "trace.csv")
        ckpt = "ckpt:" + cls.run_dir
        p = run([os.path.join(BIN, "cotrain"), "rollout", "--config", cfg, "--observer", ckpt,
                 "--target", ckpt, "--episodes", "2", "--seed", "5", "--trace", trace])
        assert p.returncode == 0, "rollout failed:\n" + p.stdout + p.stderr
        with open(trace) as f:
            rows = list(csv.DictReader(f))
        # The last row of an episode carries its end state, no action.
        cls.rows = [r for r in rows if r[ACTION_COLUMN["observer"]] != ""]
        assert len(cls.rows) > 10, "the trace has %d rows with actions" % len(cls.rows)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def export(self, agent):
        return os.path.join(self.run_dir, "export", agent + ".pt")

    def actions(self, argv, stdin):
        p = run(argv, stdin)
        self.assertEqual(p.returncode, 0, "%s: exit %d\n%s" % (" ".join(argv), p.returncode,
                                                                 p.stderr))
        return [float(v) for v in p.stdout.split()]

    def check_agent(self, agent, model):
        obs = "".join(",".join(r[c] for c in OBS_COLUMNS[agent]) + "\n" for r in self.rows)
        expected = [float(r[ACTION_COLUMN[agent]]) for r in self.rows]
        py = self.actions(["/usr/bin/python3", PY_EXAMPLE, model], obs)
        cc = self.actions([os.path.join(BIN, "load_policy"), model], obs)
        for name, got in (("load_policy.py", py), ("load_policy", cc)):
            self.assertEqual(len(got), len(expected), "%s printed %d actions for %d observations"
                             % (name, len(got), len(expected)))
            for i, (g, e) in enumerate(zip(got, expected)):
                self.assertTrue(math.isfinite(g) and -1.0 <= g <= 1.0, "%s row %d: %r" % (name, i, g))
                self.assertAlmostEqual(g, e, delta=1e-5, msg="%s's %s action at trace row %d"
                                       % (name, agent, i))
        for i, (a, b) in enumerate(zip(py, cc)):
            self.assertAlmostEqual(a, b, delta=1e-6, msg="Python and C++ differ at row %d" % i)
        # The actions are not all one value (a policy that ignored its input would pass above
        # only if cotrain's did too, but say so plainly).
        self.assertGreater(max(expected) - min(expected), 1e-4)

    def test_observer_export_acts_as_cotrain(self):
        self.check_agent("observer", self.export("observer"))

    def test_target_export_acts_as_cotrain(self):
        self.check_agent("target", self.export("target"))

    def test_both_refuse_the_other_agents_file(self):
        for argv in (["/usr/bin/python3", PY_EXAMPLE], [os.path.join(BIN, "load_policy")]):
            p = run(argv + [self.export("target"), "--expect-agent", "observer"], "")
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertEqual(len(p.stderr.strip().splitlines()), 1, p.stderr)
            self.assertIn("target's policy, not the observer's", p.stderr)
            # A line of the wrong width is refused, not guessed at.
            p = run(argv + [self.export("observer")], "0.1,0.2,0.3\n")
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn("expected 6", p.stderr)


if __name__ == "__main__":
    try:
        import torch  # noqa: F401
    except ImportError:
        print("python3-torch is not installed: skipped")
        sys.exit(77)
    unittest.main(verbosity=2)
