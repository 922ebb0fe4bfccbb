"""scripts/robustness_table.py against hand-computed values on fake `cotrain exploit` outputs."""
import json
import os
import subprocess
import tempfile
import unittest


def cell(mean, two_sigma=0.0):
    return {"mean": mean, "two_sigma": two_sigma}


def write(root, name, partner, p, rnd, br, ospa, worst=None):
    d = os.path.join(root, "ex-" + name)
    os.makedirs(d)
    runs = [{"observer_return": cell(br, 3.0), "ospa": cell(ospa)}] * (1 if worst is None else 2)
    j = {"best_response": {"runs": runs, "observer_return_mean": br,
                           "observer_return_min": br if worst is None else worst,
                           "ospa_mean": ospa},
         "opponents": {"partner": None if partner is None else {"observer_return": cell(partner)},
                       "p": {"observer_return": cell(p)}, "random": {"observer_return": cell(rnd)}},
         "exploitability": {"p": p - br, "partner": None if partner is None else partner - br}}
    with open(os.path.join(d, "exploit.json"), "w") as f:
        json.dump(j, f)


class RobustnessTableTest(unittest.TestCase):
    def test_rows_and_group_means(self):
        with tempfile.TemporaryDirectory() as root:
            write(root, "pool-1", 100.0, 200.0, 50.0, 150.0, 300.0)
            write(root, "pool-2", 300.0, 100.0, 70.0, 50.0, 400.0, worst=20.0)
            write(root, "p-101", None, 80.0, 70.0, 60.0, 480.0)
            write(root, "p-102", None, 80.0, 70.0, 40.0, 470.0)
            out = subprocess.run(["/usr/bin/python3", "scripts/robustness_table.py", root],
                                 check=True, capture_output=True, text=True).stdout
        lines = out.splitlines()
        row = next(l for l in lines if "| pool-1 |" in l)
        self.assertIn("| 1 | 100.00 | 200.00 | 50.00 | 150.00 | 150.00 | 300.0 | 50.00 | -50.00 |",
                      row)
        row2 = next(l for l in lines if "| pool-2 |" in l)
        self.assertIn("| 2 | 300.00 | 100.00 | 70.00 | 50.00 | 20.00 | 400.0 |", row2)
        mean = next(l for l in lines if l.startswith("| co-trained, opponent pool on | mean"))
        # partner 200 ± 100, P 150 ± 50, BR 100 ± 50, lost vs P (50, 50) = 50 ± 0,
        # lost vs partner (-50, 250) = 100 ± 150.
        self.assertIn("**200.00** ± 100.00", mean)
        self.assertIn("**100.00** ± 50.00 | **85.00** ± 65.00 |", mean)  # BR mean, worst BR
        self.assertIn("350.0 ± 50.0", mean)
        self.assertIn("**50.00** ± 0.00 | **100.00** ± 150.00 |", mean)
        pmean = next(l for l in lines if l.startswith("| P-controller | mean"))
        self.assertIn("| n/a | **80.00** ± 0.00 |", pmean)
        self.assertIn("**30.00** ± 10.00 | n/a |", pmean)
        self.assertFalse(any(l.startswith("| random") for l in lines))  # no runs, no rows


if __name__ == "__main__":
    unittest.main()
