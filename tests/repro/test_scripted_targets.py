"""scripts/scripted_targets.py: the hand-written targets load in `cotrain rollout` / `cotrain eval`
and act as documented (docs/training.md, "What makes a target an adversary").

Run from the repository root: /usr/bin/python3 -m unittest discover -s tests/repro -p 'test_*.py'
"""
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(__file__))
from test_repro import ROOT, cotrain_bin  # noqa: E402


class ScriptedTargetsTest(unittest.TestCase):
    def test_actions_in_a_rollout_and_eval_cells(self):
        cotrain = os.path.join(cotrain_bin(), "cotrain")
        with tempfile.TemporaryDirectory() as d:
            p = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "scripts", "scripted_targets.py"), d],
                               capture_output=True, text=True, timeout=120)
            self.assertEqual(p.returncode, 0, p.stderr)
            for name in ("circle", "straight", "seek_circle"):
                self.assertTrue(os.path.isfile(os.path.join(d, name + ".pt")), name)
            # Each row's a_tgt against what the policy must do with that row's target observation.
            expected = {
                "circle": lambda o: 1.0,
                "straight": lambda o: 0.0,
                "seek_circle": lambda o: 1.0 if o[1] * 5000.0 <= 1000.0 else
                max(-1.0, min(1.0, 3.0 * math.atan2(o[2], o[3]) / math.pi)),
            }
            for name, want in expected.items():
                trace = os.path.join(d, name + ".csv")
                r = subprocess.run([cotrain, "rollout", "--observer", "p", "--target",
                                    f"ts:{d}/{name}.pt", "--episodes", "2", "--seed", "7", "--trace", trace],
                                   capture_output=True, text=True, timeout=120)
                self.assertEqual(r.returncode, 0, r.stderr)
                with open(trace) as f:
                    rows = [x for x in csv.DictReader(f) if x["a_tgt"] != ""]
                self.assertGreater(len(rows), 10)
                near = 0
                for x in rows:
                    o = [float(x[f"o_tgt{i}"]) for i in range(4)]
                    near += o[1] * 5000.0 <= 1000.0
                    self.assertAlmostEqual(float(x["a_tgt"]), want(o), places=5, msg=f"{name} t={x['t']}")
                if name == "seek_circle":
                    self.assertGreater(near, 0)  # both branches were taken
                    self.assertLess(near, len(rows))
            e = subprocess.run([cotrain, "eval", "--observer", "p", "--target",
                                f"p,ts:{d}/circle.pt", "--episodes", "3", "--seed", "7", "--format", "json"],
                               capture_output=True, text=True, timeout=120)
            self.assertEqual(e.returncode, 0, e.stderr)
            cells = json.loads(e.stdout)["cells"]
            self.assertEqual(len(cells), 2)
            self.assertTrue(all(c["episodes"] == 3 for c in cells))


if __name__ == "__main__":
    unittest.main()
