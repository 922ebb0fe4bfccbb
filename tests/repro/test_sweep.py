"""Tests of the sweep tool: scripts/sweep_table.py against hand-computed counts, and
scripts/sweep.sh end to end on a tiny budget (two configs, two seeds each).

Run from the repository root: /usr/bin/python3 -m unittest discover -s tests/repro -p 'test_*.py'
"""
import json
import os
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
sys.path.insert(0, os.path.dirname(__file__))
import repro_aggregate as agg  # noqa: E402
import sweep_compare  # noqa: E402
import sweep_table  # noqa: E402
from test_repro import ROLES, TINY_CONFIG, cotrain_bin, write_eval  # noqa: E402


def cell(observer, target, ret, ospa):
    return {"observer": observer, "target": target, "episodes": 4, "return_mean": ret,
            "return_2sigma": 1.0, "ospa_mean": ospa, "ospa_2sigma": 1.0, "length_mean": 100.0}


def make_reproduction(d):
    """Two runs. run-1: co-trained observer 300 / 100 m against every target; the P observer 450 m
    everywhere, return 60 against run-1's target, 80 against the P target, 70 against random.
    run-2: co-trained observer 35 / 440 m against its own target (loses on return to P's 40, wins
    on OSPA), 200 / 300 m against the others."""
    runs = []
    for k, own in ((1, (300.0, 100.0)), (2, (35.0, 440.0))):
        values = {}
        for t in ROLES:
            for o in ROLES:
                values[(t, o)] = (10.0, 1.0, 490.0, 1.0)  # random observer everywhere
            co = own if t == "cotrained" else ((300.0, 100.0) if k == 1 else (200.0, 300.0))
            values[(t, "cotrained")] = (co[0], 5.0, co[1], 5.0)
            p_vs = {"cotrained": 60.0 if k == 1 else 40.0, "p": 80.0, "random": 70.0}[t]
            values[(t, "p")] = (p_vs, 5.0, 450.0, 5.0)
        path = os.path.join(d, "eval-%d.json" % k)
        write_eval(path, "run-%d" % k, values)
        runs.append(("run-%d" % k, agg.load_matrix(path)))
        rd = os.path.join(d, "runs", "run-%d" % k)
        os.makedirs(rd)
        with open(os.path.join(rd, "metrics.csv"), "w") as f:
            f.write("iteration,observer_explained_var,target_explained_var\n")
            for i in range(30):  # the last 20 rows count: observer 0.5, target 0.1 (run 1)
                f.write("%d,%s,%s\n" % (i, "0.5" if i >= 10 else "-3",
                                        ("0.1" if k == 1 else "0.4") if i >= 10 else "9"))
    res = agg.aggregate(runs)
    with open(os.path.join(d, "results.json"), "w") as f:
        json.dump(res, f)
    # Cross-run: observer of run i against target of run j, and the P observer.
    obs = {1: "ts:%s/runs/run-1/export/observer.pt" % d, 2: "ts:%s/runs/run-2/export/observer.pt" % d}
    tgt = {1: "ts:%s/runs/run-1/export/target.pt" % d, 2: "ts:%s/runs/run-2/export/target.pt" % d}
    cells = [cell(obs[1], tgt[1], 300.0, 100.0), cell(obs[2], tgt[2], 35.0, 440.0),
             cell(obs[1], tgt[2], 90.0, 400.0),   # beats P's 40 on return and its 450 m
             cell(obs[2], tgt[1], 50.0, 460.0),   # loses to P's 60, OSPA 460 > 450: loses both
             cell("p", tgt[1], 60.0, 450.0), cell("p", tgt[2], 40.0, 450.0),
             # Against the P-controller target: the unseen adversary's reference.
             cell(obs[1], "p", 250.0, 100.0), cell(obs[2], "p", 100.0, 200.0),
             cell("p", "p", 80.0, 450.0)]
    with open(os.path.join(d, "crossrun.json"), "w") as f:
        json.dump({"cells": cells}, f)
    # Best responses (cotrain exploit's exploit.json): the observer's return against each.
    for where, side, returns in (("runs/run-1", "observer", (200.0, 150.0)),
                                 ("runs/run-2", "observer", (40.0, 90.0)),
                                 (".", "p-observer", (30.0, 35.0)),
                                 ("runs/run-1", "target", (300.0, 250.0)),
                                 ("runs/run-2", "target", (80.0, 120.0)),
                                 (".", "p-target", (400.0, 380.0))):
        ed = os.path.join(d, where, "exploit-" + side)
        os.makedirs(ed)
        with open(os.path.join(ed, "exploit.json"), "w") as f:
            json.dump({"steps": 4096, "seeds": [101, 102], "best_response": {"runs": [
                {"observer_return": {"mean": r, "two_sigma": 1.0}} for r in returns]}}, f)


class SweepTableTest(unittest.TestCase):
    def test_counts_hand_computed(self):
        with tempfile.TemporaryDirectory() as d:
            make_reproduction(d)
            s = sweep_table.summarize(d)
            c = s["cells"]
            self.assertEqual((c["cotrained"]["beats_return"], c["cotrained"]["beats_ospa"]), (1, 2))
            self.assertEqual((c["p"]["beats_return"], c["p"]["beats_ospa"]), (2, 2))
            self.assertEqual((c["random"]["beats_return"], c["random"]["beats_ospa"]), (2, 2))
            self.assertEqual(s["beats_all"], 1)
            self.assertAlmostEqual(c["random"]["co_return"][0], 250.0)
            self.assertAlmostEqual(c["random"]["co_return"][1], 100.0)  # 2 sigma, ddof 0
            # Adversary: P observer 60 and 40 against the co-trained targets, 80 against P.
            self.assertAlmostEqual(s["adversary_ratio"][0], 0.625)
            self.assertAlmostEqual(s["adversary_ratio_of_means"], 0.625)
            ev = s["critic_ev"]
            self.assertAlmostEqual(ev["observer"]["mean"], 0.5)
            self.assertEqual(ev["observer"]["runs_at_least"], 2)
            self.assertEqual(ev["target"]["runs_at_least"], 1)
            g = s["generalisation"]
            self.assertEqual((g["pairs"], g["won_return"], g["won_ospa"]), (2, 1, 1))
            self.assertEqual(g["wins_per_run"], {"run-1": 1, "run-2": 0})
            # Unseen adversary: target 1 vs observer 2, 50 / 100; target 2 vs observer 1, 90 / 250.
            ua = s["unseen_adversary"]
            self.assertEqual(ua["pairs"], 2)
            self.assertAlmostEqual(ua["ratio"][0], (0.5 + 0.36) / 2)
            self.assertAlmostEqual(ua["ratio"][1], 2 * 0.07)
            # Worst cases: the observer's lowest return over its best responses, the target's
            # highest; the P-controller's the same way.
            ex = s["exploitability"]
            self.assertEqual(ex["observer"]["worst_per_run"], {"run-1": 150.0, "run-2": 40.0})
            self.assertAlmostEqual(ex["observer"]["worst_median"], 95.0)
            self.assertEqual(ex["observer"]["runs_at_least"], 1)
            self.assertEqual(ex["observer"]["p_worst"], 30.0)
            self.assertEqual(ex["target"]["worst_per_run"], {"run-1": 300.0, "run-2": 120.0})
            self.assertAlmostEqual(ex["target"]["worst_median"], 210.0)
            self.assertEqual(ex["target"]["p_worst"], 400.0)
            md = sweep_table.summary_md(s, "tiny")
            self.assertIn("| random | 250.0 ± 100.0 |", md)
            self.assertIn("**1/2**", md)
            self.assertIn("other runs' co-trained targets (2 pairs)", md)
            self.assertIn("median **95.0**", md)
            self.assertIn("runs >= 150: **1/2**; per run 150.0 / 40.0", md)
            self.assertIn("same budget: 30.0", md)
            self.assertIn("**0.43 ± 0.14**", md)
            comparison = sweep_table.comparison_md([("tiny", s)])
            self.assertIn("| tiny | 2 | 95.0 (1/2) | 210.0 | 1/2 | 2/2 | 2/2 | 1 | 250.0 | 1/2 (50%) "
                          "| 0.43 | 0.62 | 2 / 1 |", comparison)

    def test_comparison_ranks_by_the_observers_worst_case(self):
        with tempfile.TemporaryDirectory() as d:
            make_reproduction(d)
            weak = sweep_table.summarize(d)
            strong = json.loads(json.dumps(weak))
            strong["exploitability"]["observer"]["worst_median"] = 300.0
            none = json.loads(json.dumps(weak))
            none["exploitability"] = None
            rows = [line for line in sweep_table.comparison_md(
                [("none", none), ("weak", weak), ("strong", strong)]).splitlines()
                if line.startswith("| ") and not line.startswith("| config")]
            self.assertEqual([r.split(" | ")[0] for r in rows], ["| strong", "| weak", "| none"])

    def test_missing_results_is_an_error(self):
        with tempfile.TemporaryDirectory() as d:
            p = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "scripts", "sweep_table.py"), d],
                               capture_output=True, text=True)
            self.assertEqual(p.returncode, 1)
            self.assertIn("results.json", p.stderr)


def write_two_configs(d):
    """small.yaml (the tiny config) and normalised.yaml (the same with value normalisation)."""
    a, b = os.path.join(d, "small.yaml"), os.path.join(d, "normalised.yaml")
    with open(a, "w") as f:
        f.write(TINY_CONFIG)
    with open(b, "w") as f:
        f.write(TINY_CONFIG.replace("ppo:\n", "ppo:\n  value_normalization: true\n"))
    return a, b


class SweepCompareTest(unittest.TestCase):
    @staticmethod
    def results(own):
        """per_run with the co-trained observer's return `own[i]` against every target of run i."""
        return {"per_run": {"run-%d" % (i + 1): {"%s|cotrained" % t: {"return_mean": r}
                                                 for t in ("cotrained", "p", "random")}
                            for i, r in enumerate(own)}}

    def test_hand_computed_means_and_permutation_p(self):
        a, b = self.results([1.0, 2.0, 3.0]), self.results([4.0, 5.0, 6.0])
        self.assertEqual(sweep_compare.returns(a, "p"), [1.0, 2.0, 3.0])
        m, sd = sweep_compare.mean_sd([1.0, 2.0, 3.0])
        self.assertAlmostEqual(m, 2.0)
        self.assertAlmostEqual(sd, 1.0)
        # Of the 20 ways to split the six values 3 / 3, two (this one and its mirror) reach
        # |difference| 3: p = 0.1.
        p = sweep_compare.permutation_p([1.0, 2.0, 3.0], [4.0, 5.0, 6.0], 20000, 1)
        self.assertAlmostEqual(p, 0.1, delta=0.01)
        self.assertEqual(sweep_compare.permutation_p([1.0, 2.0], [2.0, 1.0], 100, 1), 1.0)
        t = sweep_compare.table(a, b, ("one", "two"), 2000, 1)
        self.assertIn("| own target | 2.0, 1.0, 3 | 5.0, 1.0, 3 | +3.0 |", t)
        self.assertEqual(len(t.splitlines()), 5)

    def test_a_run_without_the_cell_is_an_error(self):
        bad = {"per_run": {"run-1": {}}}
        with tempfile.TemporaryDirectory() as d:
            pa, pb = os.path.join(d, "a.json"), os.path.join(d, "b.json")
            with open(pa, "w") as f:
                json.dump(bad, f)
            with open(pb, "w") as f:
                json.dump(self.results([1.0]), f)
            r = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "sweep_compare.py"),
                                pa, pb], capture_output=True, text=True)
            self.assertEqual(r.returncode, 1)
            self.assertIn("run-1 has no cell cotrained|cotrained", r.stderr)
            r = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "sweep_compare.py"),
                                pa, pb, "--labels", "x"], capture_output=True, text=True)
            self.assertEqual(r.returncode, 2)


class SweepPipelineTest(unittest.TestCase):
    def test_two_configs_two_seeds_then_resume(self):
        with tempfile.TemporaryDirectory() as d:
            a, b = write_two_configs(d)
            out = os.path.join(d, "sweep")
            cmd = [os.path.join(ROOT, "scripts", "sweep.sh"), "--configs", a + "," + b, "--seeds", "2",
                   "--steps", "1024", "--out", out, "--episodes", "2", "--cross-episodes", "2",
                   "--exploit-steps", "512", "--exploit-seeds", "1"]
            env = dict(os.environ, COTRAIN_BIN=cotrain_bin())
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=400)
            self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
            with open(os.path.join(out, "summary.md")) as f:
                md = f.read()
            self.assertIn("| small | 2 |", md)
            self.assertIn("| normalised | 2 |", md)
            self.assertIn("## normalised: 2 runs", md)
            for name in ("small", "normalised"):
                with open(os.path.join(out, name, "crossrun.json")) as f:
                    cells = json.load(f)["cells"]
                self.assertEqual(len(cells), 3 * 3)  # (2 runs + P) observers x (2 runs + P) targets
                # Best responses against both runs' observers and targets, and the P-controller's.
                for where in ("runs/run-1/exploit-observer", "runs/run-2/exploit-target",
                              "exploit-p-observer", "exploit-p-target"):
                    with open(os.path.join(out, name, where, "exploit.json")) as f:
                        ej = json.load(f)
                    self.assertEqual((ej["steps"], ej["seeds"]), (512, [101]))
                # Each run trained on one thread: the copy of the config says so.
                with open(os.path.join(out, name, "config.yaml")) as f:
                    self.assertIn("num_threads: 1", f.read())
            with open(os.path.join(out, "summary.json")) as f:
                j = json.load(f)
            self.assertEqual(sorted(j.keys()), ["normalised", "small"])
            for name in ("small", "normalised"):
                self.assertEqual(j[name]["exploitability"]["observer"]["runs"], 2)
                self.assertIsNotNone(j[name]["exploitability"]["target"]["p_worst"])
                self.assertEqual(j[name]["unseen_adversary"]["pairs"], 2)
            self.assertIn("observer's worst case", md)
            # Rerun: nothing is trained again.
            p2 = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=200)
            self.assertEqual(p2.returncode, 0, p2.stdout + p2.stderr)
            with open(os.path.join(out, "small", "reproduce.log")) as f:
                log = f.read()
            self.assertIn("run-2 already trained, skipped", log)
            self.assertIn("best responses: 0 exploit runs to do", log)

    def test_k8s_indexed_job_then_collect(self):
        """--k8s-job writes a Job that check_manifests.py accepts; running its pod script for
        every index with the real cotrain (what each pod does) and then the same sweep.sh command
        without --k8s-job trains nothing more and writes the tables."""
        import yaml
        with tempfile.TemporaryDirectory() as d:
            a, b = write_two_configs(d)
            out, job = os.path.join(d, "sweep"), os.path.join(d, "job.yaml")
            cmd = [os.path.join(ROOT, "scripts", "sweep.sh"), "--configs", a + "," + b, "--seeds", "2",
                   "--steps", "1024", "--out", out, "--episodes", "2", "--cross-episodes", "2",
                   "--first-seed", "5", "--exploit-steps", "0"]
            env = dict(os.environ, COTRAIN_BIN=cotrain_bin())
            p = subprocess.run(cmd + ["--k8s-job", job, "--k8s-parallelism", "3"], capture_output=True,
                               text=True, env=env, timeout=60)
            self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
            self.assertFalse(os.path.exists(os.path.join(out, "small", "runs")))  # nothing trained
            c = subprocess.run(["/usr/bin/python3", os.path.join(ROOT, "scripts", "check_manifests.py"),
                                "--sweep-job", job], capture_output=True, text=True, timeout=120)
            self.assertEqual(c.returncode, 0, c.stdout + c.stderr)
            with open(job) as f:
                docs = list(yaml.safe_load_all(f))
            cm = next(x for x in docs if x["kind"] == "ConfigMap")
            jb = next(x for x in docs if x["kind"] == "Job")
            self.assertEqual(jb["spec"]["completions"], 4)
            self.assertEqual(jb["spec"]["parallelism"], 3)
            configs = os.path.join(d, "configs")
            os.makedirs(configs)
            for key, text in cm["data"].items():
                with open(os.path.join(configs, key), "w") as f:
                    f.write(text)
            ctr = jb["spec"]["template"]["spec"]["containers"][0]
            pod_env = dict(os.environ, **{e["name"]: e["value"] for e in ctr["env"]})
            pod_env.update(COTRAIN_RESULTS=out, COTRAIN_CONFIGS=configs,
                           PATH=cotrain_bin() + os.pathsep + os.environ["PATH"])
            logs = []
            for i in range(4):
                r = subprocess.run(ctr["command"], env=dict(pod_env, JOB_COMPLETION_INDEX=str(i)),
                                   capture_output=True, text=True, timeout=120)
                self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
                logs.append(r.stdout)
            # Index 3 is normalised run-2, trained with seed 5 - 1 + 2.
            self.assertIn("normalised run-2, seed 6", logs[3])
            self.assertTrue(os.path.isfile(os.path.join(out, "normalised", "runs", "run-2", "export",
                                                        "target.pt")))
            p2 = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
            self.assertEqual(p2.returncode, 0, p2.stdout + p2.stderr)
            for name in ("small", "normalised"):
                with open(os.path.join(out, name, "reproduce.log")) as f:
                    log = f.read()
                self.assertIn("run-1 already trained, skipped", log)
                self.assertIn("run-2 already trained, skipped", log)
            with open(os.path.join(out, "summary.md")) as f:
                md = f.read()
            self.assertIn("| small | 2 |", md)
            self.assertIn("| normalised | 2 |", md)
            bad = subprocess.run(cmd + ["--k8s-job", job, "--trainer", "service"], capture_output=True,
                                 text=True, env=env, timeout=60)
            self.assertEqual(bad.returncode, 2)
            self.assertIn("--k8s-job", bad.stderr)

    def test_bad_arguments(self):
        sh = os.path.join(ROOT, "scripts", "sweep.sh")
        with tempfile.TemporaryDirectory() as d:
            bad = os.path.join(d, "bad.yaml")
            with open(bad, "w") as f:
                f.write("ppo:\n  lr: -1\n")
            env = dict(os.environ, COTRAIN_BIN=cotrain_bin())
            p = subprocess.run([sh, "--configs", bad, "--seeds", "2", "--steps", "10", "--out", d],
                               capture_output=True, text=True, env=env)
            self.assertEqual(p.returncode, 2)
            self.assertIn("ppo.lr", p.stderr)
            dup = os.path.join(d, "x", "bad.yaml")
            os.makedirs(os.path.dirname(dup))
            with open(dup, "w") as f:
                f.write(TINY_CONFIG)
            with open(bad, "w") as f:
                f.write(TINY_CONFIG)
            p = subprocess.run([sh, "--configs", bad + "," + dup, "--seeds", "1", "--steps", "10",
                                "--out", d], capture_output=True, text=True, env=env)
            self.assertEqual(p.returncode, 2)
            self.assertIn("two configs are named 'bad'", p.stderr)
            p = subprocess.run([sh, "--seeds", "1"], capture_output=True, text=True)
            self.assertEqual(p.returncode, 2)
            self.assertIn("required", p.stderr)


if __name__ == "__main__":
    unittest.main()
