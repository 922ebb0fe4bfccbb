"""Tests of the reproduction pipeline: aggregation against hand-computed values, the plot
scripts headless on synthetic inputs, and scripts/reproduce.sh end to end on a tiny budget.

Run from the repository root: /usr/bin/python3 -m unittest discover -s tests/repro -p 'test_*.py'
The pipeline tests need $COTRAIN_BIN (default build/bin) with the three binaries.
"""
import csv
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "tests", "testing"))
from tiny_config import tiny_config  # noqa: E402
sys.path.insert(0, os.path.join(ROOT, "scripts"))
import repro_aggregate as agg  # noqa: E402

PY = "/usr/bin/python3"
ROLES = ["cotrained", "p", "random"]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def spec(role, run, agent):
    return {"cotrained": "ts:/runs/%s/export/%s.pt" % (run, agent)}.get(role, role)


def write_eval(path, run, values):
    """values[(target, observer)] = (return_mean, return_2sigma, ospa_mean, ospa_2sigma)."""
    cells = []
    for t in ROLES:
        for o in ROLES:
            rm, r2, om, o2 = values[(t, o)]
            cells.append({"observer": spec(o, run, "observer"), "target": spec(t, run, "target"),
                          "episodes": 5, "return_mean": rm, "return_2sigma": r2, "ospa_mean": om,
                          "ospa_2sigma": o2, "length_mean": 300.0})
    with open(path, "w") as f:
        json.dump({"cells": cells}, f)


def synthetic(k):
    """Run k's matrix: co-trained cells vary with k, baseline-vs-baseline cells are constant."""
    v = {}
    for i, t in enumerate(ROLES):
        for j, o in enumerate(ROLES):
            base = 100.0 * (3 - j) + 10.0 * i
            if o == "cotrained" or t == "cotrained":
                rm = base + [0.0, 30.0, 12.0, 6.0][k]
            else:
                rm = base
            v[(t, o)] = (rm, 2.0 * k + j, 500.0 - rm, float(k))
    return v


class AggregateTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def make(self, ks):
        args = []
        for k in ks:
            p = os.path.join(self.d, "run-%d.json" % k)
            write_eval(p, "run-%d" % k, synthetic(k))
            args.append("run-%d=%s" % (k, p))
        return args

    def test_three_runs_hand_computed(self):
        out = os.path.join(self.d, "out")
        self.assertEqual(agg.main(["--out", out] + self.make([1, 2, 3])), 0)
        with open(os.path.join(out, "results.json")) as f:
            r = json.load(f)
        # co-trained vs co-trained: 300 + {30, 12, 6}: mean 316, population sigma
        # sqrt(((14)^2 + (-4)^2 + (-10)^2) / 3) = sqrt(104) -> 2 sigma = 20.396
        c = r["table1"]["cotrained"]["cotrained"]
        self.assertAlmostEqual(c["mean"], 316.0)
        self.assertAlmostEqual(c["two_sigma_runs"], 2.0 * math.sqrt(104.0))
        self.assertEqual(c["per_run"], [330.0, 312.0, 306.0])
        # P observer vs P target: 200 + 10 in every run: sigma over runs 0 (paper: "sigma = 0").
        c = r["table1"]["p"]["p"]
        self.assertAlmostEqual(c["mean"], 210.0)
        self.assertEqual(c["two_sigma_runs"], 0.0)
        # Table 2: mean over runs of the 2 sigma over episodes: observer random (j = 2): 2k + 2
        self.assertAlmostEqual(r["table2"]["p"]["random"]["mean_two_sigma_episodes"], (4 + 6 + 8) / 3)
        self.assertEqual(r["table2"]["p"]["random"]["per_run"], [4.0, 6.0, 8.0])
        # Table 3: OSPA = 500 - return: mean 184, same 2 sigma.
        c = r["table3"]["cotrained"]["cotrained"]
        self.assertAlmostEqual(c["mean"], 184.0)
        self.assertAlmostEqual(c["two_sigma_runs"], 2.0 * math.sqrt(104.0))
        # median of {330, 312, 306} is 312: run-2.
        self.assertEqual(r["median_run"], "run-2")
        self.assertEqual(r["episodes"], 5)
        # co-trained observer column j = 0 beats P (j = 1) by 100 in return and OSPA.
        self.assertEqual(r["exceptions"], [])
        self.assertEqual(len(r["checks"]), 9)
        for i in (1, 2, 3):
            with open(os.path.join(out, "table%d.md" % i)) as f:
                text = f.read()
            rows = [ln for ln in text.splitlines() if ln.startswith("| ") and "Observer" not in ln]
            self.assertEqual(len(rows), 3, text)
            self.assertIn("run-2", text)
        with open(os.path.join(out, "table1.md")) as f:
            self.assertIn("316.00 +- 20.4", f.read())

    def test_even_runs_lower_median(self):
        out = os.path.join(self.d, "out2")
        self.assertEqual(agg.main(["--out", out] + self.make([1, 2])), 0)
        with open(os.path.join(out, "results.json")) as f:
            r = json.load(f)
        # {330 (run-1), 312 (run-2)}: the lower median is run-2.
        self.assertEqual(r["median_run"], "run-2")
        self.assertAlmostEqual(r["table1"]["cotrained"]["cotrained"]["two_sigma_runs"], 18.0)
        self.assertEqual(agg.median_run(["a", "b", "c", "d"], [4.0, 1.0, 3.0, 2.0]), "d")
        self.assertEqual(agg.median_run(["a", "b", "c"], [5.0, 5.0, 5.0]), "b")

    def test_exceptions_and_errors(self):
        v = synthetic(1)
        v[("random", "cotrained")] = (10.0, 1.0, 499.0, 1.0)  # loses to P against the random target
        p = os.path.join(self.d, "bad.json")
        write_eval(p, "run-9", v)
        out = os.path.join(self.d, "out3")
        self.assertEqual(agg.main(["--out", out, "run-9=" + p]), 0)
        with open(os.path.join(out, "results.json")) as f:
            r = json.load(f)
        self.assertEqual(r["exceptions"], [{"run": "run-9", "target": "random",
                                            "return_beats_p": False, "ospa_below_p": False}])
        with open(p, "w") as f:
            json.dump({"cells": []}, f)
        self.assertEqual(agg.main(["--out", out, "run-9=" + p]), 1)


def write_metrics(path, n, with_eval, seed):
    cols = ["iteration", "env_steps", "observer_return", "ospa"]
    if with_eval:
        cols += [c + s for c in ("eval_cotrained", "eval_p", "eval_random") for s in ("_return", "_ospa")]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for i in range(1, n + 1):
            row = [i, 4096 * i + seed * 7, 20 + i * (1 + 0.1 * seed), 480 - i]
            if with_eval:
                row += ([100 + i, 300, 40, 420, 25, 470] if i % 3 == 0 else ["nan"] * 6)
            w.writerow(row)


def write_trace(path):
    cols = ("episode,t,obs_x,obs_y,obs_phi,obs_omega,tgt_x,tgt_y,tgt_phi,tgt_omega,measured,z_range,"
            "z_bearing,est_px,est_py,est_vx,est_vy,p00,p01,p02,p03,p11,p12,p13,p22,p23,p33,entropy,"
            "kappa,o_obs0,o_obs1,o_obs2,o_obs3,o_obs4,o_obs5,o_tgt0,o_tgt1,o_tgt2,o_tgt3,r_obs,r_tgt,"
            "terminated,truncated,a_obs,a_tgt").split(",")
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for t in range(120):
            d = dict.fromkeys(cols, "0")
            d.update(episode=0, t=t, obs_x=100 * t, obs_y=1000 * math.sin(t / 20), obs_phi=0.3,
                     tgt_x=50 * t, tgt_y=20 * t, tgt_phi=0.1, measured=t % 2, est_px=50 * t + 5,
                     est_py=20 * t - 5, p00=900 + t, p01=100, p11=400 + t, r_obs=0.5)
            if t % 2 == 0:
                d.update(z_range="", z_bearing="")
            w.writerow([d[c] for c in cols])


class PlotTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name
        self.env = dict(os.environ, MPLBACKEND="Agg")
        self.env.pop("DISPLAY", None)

    def tearDown(self):
        self.tmp.cleanup()

    def run_script(self, name, *args):
        p = subprocess.run([PY, os.path.join(ROOT, "scripts", name)] + list(args), env=self.env,
                           capture_output=True, text=True, timeout=120)
        self.assertEqual(p.returncode, 0, p.stderr)
        return p

    def assert_png(self, path):
        with open(path, "rb") as f:
            self.assertEqual(f.read(8), PNG_MAGIC)
        self.assertLess(os.path.getsize(path), 300 * 1024)

    def test_training_curve_with_and_without_eval_columns(self):
        m = []
        for k in range(3):
            p = os.path.join(self.d, "m%d.csv" % k)
            write_metrics(p, 30, with_eval=(k != 1), seed=k)
            m.append(p)
        out = os.path.join(self.d, "curve.png")
        self.run_script("plot_training_curve.py", "--out", out, *m)
        self.assert_png(out)

    def test_episode(self):
        tr = os.path.join(self.d, "trace.csv")
        write_trace(tr)
        out = os.path.join(self.d, "ep.png")
        p = self.run_script("plot_episode.py", "--trace", tr, "--out", out, "--every", "30")
        self.assertIn("60 measured", p.stdout)
        self.assert_png(out)

    def test_crossplay(self):
        args = []
        for k in (1, 2, 3):
            p = os.path.join(self.d, "e%d.json" % k)
            write_eval(p, "run-%d" % k, synthetic(k))
            args.append("run-%d=%s" % (k, p))
        self.assertEqual(agg.main(["--out", self.d] + args), 0)
        out = os.path.join(self.d, "cp.png")
        self.run_script("plot_crossplay.py", "--results", os.path.join(self.d, "results.json"),
                        "--out", out)
        self.assert_png(out)

    def test_compare_with_paper(self):
        args = []
        for k in (1, 2, 3):
            p = os.path.join(self.d, "c%d.json" % k)
            write_eval(p, "run-%d" % k, synthetic(k))
            args.append("run-%d=%s" % (k, p))
        self.assertEqual(agg.main(["--out", self.d] + args), 0)
        p = self.run_script("repro_compare.py", "--results", os.path.join(self.d, "results.json"))
        self.assertIn("| Co-Training | 316.00 ± 20.4 | 146.34 ± 15.1 |", p.stdout)
        self.assertIn("| run-2 (median) |", p.stdout)
        self.assertIn("return in 9 of 9 run/target pairs, OSPA in 9 of 9; exceptions (bold): none", p.stdout)

    def test_bad_input_is_a_clear_error(self):
        p = os.path.join(self.d, "empty.csv")
        with open(p, "w") as f:
            f.write("a,b\n")
        r = subprocess.run([PY, os.path.join(ROOT, "scripts", "plot_training_curve.py"), "--out",
                            os.path.join(self.d, "x.png"), p], capture_output=True, text=True)
        self.assertEqual(r.returncode, 1)
        self.assertIn("no rows", r.stderr)


TINY_CONFIG = tiny_config(checkpoint_every=2, eval_every=2, eval_episodes=2)


def cotrain_bin():
    return os.environ.get("COTRAIN_BIN", os.path.join(ROOT, "build", "bin"))


def tiny_train_sh(d):
    """TINY_CONFIG written into d, a run dir in d, and the environment for scripts/train.sh on the
    built binaries: (config, run dir, env)."""
    cfg = os.path.join(d, "tiny.yaml")
    with open(cfg, "w") as f:
        f.write(TINY_CONFIG)
    env = dict(os.environ, COTRAIN_BUILD_DIR=os.path.dirname(cotrain_bin()), COTRAIN_SKIP_BUILD="1")
    return cfg, os.path.join(d, "run"), env


class PipelineTest(unittest.TestCase):
    def test_tiny_pipeline(self):
        self.assertTrue(os.access(os.path.join(cotrain_bin(), "cotrain"), os.X_OK), cotrain_bin())
        with tempfile.TemporaryDirectory() as d:
            cfg = os.path.join(d, "tiny.yaml")
            with open(cfg, "w") as f:
                f.write(TINY_CONFIG)
            out = os.path.join(d, "r")
            cmd = [os.path.join(ROOT, "scripts", "reproduce.sh"), "--runs", "2", "--steps", "2048",
                   "--out", out, "--config", cfg, "--episodes", "3", "--trainer", "local",
                   "--curve-episodes", "2", "--exploit-steps", "512", "--exploit-seeds", "2",
                   "--exploit-config", cfg, "--exploit-sides", "observer"]
            env = dict(os.environ, COTRAIN_BIN=cotrain_bin())
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
            self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
            for name in ("table1.md", "table2.md", "table3.md", "results.json", "training_curve.png",
                         "episode.png", "crossplay.png", "median_trace.csv"):
                self.assertTrue(os.path.getsize(os.path.join(out, name)) > 0, name)
            for name in ("training_curve.png", "episode.png", "crossplay.png"):
                with open(os.path.join(out, name), "rb") as f:
                    self.assertEqual(f.read(8), PNG_MAGIC)
            with open(os.path.join(out, "results.json")) as f:
                r = json.load(f)
            self.assertEqual(r["runs"], ["run-1", "run-2"])
            self.assertEqual(r["episodes"], 3)
            self.assertIn(r["median_run"], r["runs"])
            for tab in ("table1", "table2", "table3"):
                self.assertEqual(sorted(r[tab].keys()), sorted(ROLES))
                for t in ROLES:
                    self.assertEqual(sorted(r[tab][t].keys()), sorted(ROLES))
                    for o in ROLES:
                        self.assertEqual(len(r[tab][t][o]["per_run"]), 2)
            # Static baselines with fixed seeds: no spread over runs.
            self.assertEqual(r["table1"]["p"]["p"]["two_sigma_runs"], 0.0)
            self.assertEqual(r["table3"]["random"]["random"]["two_sigma_runs"], 0.0)
            for k in (1, 2):
                self.assertTrue(os.path.isfile(os.path.join(out, "runs", "run-%d" % k, "export",
                                                            "observer.pt")))
                # The baselines' training curve: eval_* columns (PeriodicEvaluator wired into
                # train-local) or the post-hoc curve from the checkpoints.
                rd = os.path.join(out, "runs", "run-%d" % k)
                with open(os.path.join(rd, "metrics.csv")) as f:
                    header = f.readline()
                if "eval_p_return" not in header:
                    with open(os.path.join(rd, "eval_curve.csv")) as f:
                        lines = f.read().splitlines()
                    self.assertTrue(lines[0].startswith("iteration,env_steps,eval_cotrained_return"))
                    self.assertGreaterEqual(len(lines), 2)
            # Best responses: two per run against its observer, two against the P-controller;
            # none against the targets (--exploit-sides observer).
            for where in ("runs/run-1", "runs/run-2", "."):
                ed = os.path.join(out, where, "exploit-p-observer" if where == "." else
                                  "exploit-observer")
                with open(os.path.join(ed, "exploit.json")) as f:
                    ej = json.load(f)
                self.assertEqual((ej["steps"], ej["seeds"], ej["frozen_agent"]),
                                 (512, [101, 102], "observer"))
                self.assertFalse(os.path.exists(os.path.join(out, where, "exploit-target")))
            with open(os.path.join(out, "summary.json")) as f:
                sj = json.load(f)
            worst = sj["exploitability"]["observer"]["worst_per_run"]
            self.assertEqual(sorted(worst), ["run-1", "run-2"])
            self.assertNotIn("target", sj["exploitability"])
            # Rerun: everything is skipped, same tables.
            with open(os.path.join(out, "table1.md")) as f:
                before = f.read()
            p2 = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
            self.assertEqual(p2.returncode, 0, p2.stdout + p2.stderr)
            self.assertIn("run-2 already trained, skipped", p2.stdout)
            self.assertIn("cross-play already done, skipped", p2.stdout)
            self.assertIn("best responses: 0 exploit runs to do", p2.stdout)
            with open(os.path.join(out, "table1.md")) as f:
                self.assertEqual(f.read(), before)
            # Different parameters into the same directory are refused.
            p3 = subprocess.run(cmd[:4] + ["4096"] + cmd[5:], capture_output=True, text=True, env=env)
            self.assertEqual(p3.returncode, 2)
            self.assertIn("other parameters", p3.stderr)

    def test_tiny_pipeline_service(self):
        """The default trainer path: scripts/train.sh (cotrain-learner + cotrain-actor) per run."""
        for exe in ("cotrain-learner", "cotrain-actor", "cotrain"):
            self.assertTrue(os.access(os.path.join(cotrain_bin(), exe), os.X_OK), exe)
        with tempfile.TemporaryDirectory() as d:
            cfg = os.path.join(d, "tiny.yaml")
            with open(cfg, "w") as f:
                f.write(TINY_CONFIG)
            out = os.path.join(d, "r")
            cmd = [os.path.join(ROOT, "scripts", "reproduce.sh"), "--runs", "2", "--steps", "4096",
                   "--out", out, "--config", cfg, "--episodes", "2", "--trainer", "service",
                   "--curve-episodes", "2", "--exploit-steps", "0"]
            env = dict(os.environ, COTRAIN_BIN=cotrain_bin(), COTRAIN_SKIP_BUILD="1")
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
            self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
            self.assertIn("trainer service", p.stdout)
            with open(os.path.join(out, "results.json")) as f:
                r = json.load(f)
            self.assertEqual(r["runs"], ["run-1", "run-2"])
            for k in (1, 2):
                rd = os.path.join(out, "runs", "run-%d" % k)
                # The learner process wrote these, not train-local.
                self.assertTrue(os.path.isfile(os.path.join(rd, "learner.log")), rd)
                self.assertTrue(os.path.isfile(os.path.join(rd, "export", "target.pt")), rd)
                with open(os.path.join(rd, "metrics.csv")) as f:
                    rows = f.read().splitlines()
                self.assertIn("eval_p_return", rows[0])
                self.assertGreaterEqual(len(rows), 2)
            for name in ("table1.md", "table2.md", "table3.md", "training_curve.png", "episode.png",
                         "crossplay.png"):
                self.assertTrue(os.path.getsize(os.path.join(out, name)) > 0, name)

    def test_train_sh_waits_for_its_processes(self):
        """train.sh returns only when every process it started has ended and learner.log is whole."""
        with tempfile.TemporaryDirectory() as d:
            cfg, run, env = tiny_train_sh(d)
            p = subprocess.Popen([os.path.join(ROOT, "scripts", "train.sh"), "--steps", "4096",
                                  "--config", cfg, "--run-dir", run], stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, env=env,
                                 start_new_session=True)
            out, _ = p.communicate(timeout=240)
            self.assertEqual(p.returncode, 0, out)
            group = p.pid  # start_new_session: train.sh leads its own process group
            left = []
            for pid in os.listdir("/proc"):
                if not pid.isdigit():
                    continue
                try:
                    with open("/proc/%s/stat" % pid) as f:
                        fields = f.read().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                if int(fields[2]) == group and fields[0] != "Z":
                    left.append(pid)
            self.assertEqual(left, [], "processes of train.sh still running after it returned")
            with open(os.path.join(run, "learner.log")) as f:
                lines = f.read().splitlines()
            self.assertTrue(any("learner done" in line for line in lines[-3:]), lines[-3:])

    def test_train_sh_three_learner_ranks_stay_identical(self):
        """Three ranks: the group's sums give every rank the same bits, so the weight checks at
        iterations 10 and 20 pass and the run reaches its budget (a plain ring stopped it at 10)."""
        with tempfile.TemporaryDirectory() as d:
            cfg, run, env = tiny_train_sh(d)
            # 3 ranks x 256 steps an iteration: 21 iterations.
            p = subprocess.run([os.path.join(ROOT, "scripts", "train.sh"), "--learners", "3",
                                "--actors", "3", "--steps", "16000", "--config", cfg,
                                "--run-dir", run], capture_output=True, text=True, env=env,
                               timeout=240)
            logs = ""
            for name in ("learner.log", "learner-rank-1.log", "learner-rank-2.log"):
                with open(os.path.join(run, name)) as f:
                    logs += f.read()
            self.assertEqual(p.returncode, 0, p.stdout + p.stderr + logs[-3000:])
            self.assertNotIn("differ from rank 0", logs)
            for r in range(3):
                self.assertIn("learner rank %d of 3: group connected" % r, logs)
            with open(os.path.join(run, "metrics.csv")) as f:
                rows = list(csv.DictReader(f))
            self.assertGreaterEqual(len(rows), 20)
            self.assertEqual(rows[-1]["ranks"], "3")
            self.assertGreaterEqual(int(float(rows[-1]["env_steps"])), 16000)
            for agent in ("observer", "target"):
                self.assertTrue(os.path.isfile(os.path.join(run, "export", agent + ".pt")), agent)

    def test_train_sh_gives_two_ranks_a_cpu_each(self):
        """With as many CPUs as ranks, rank r's last agent thread of each update runs on the r-th
        CPU this script may use (cotrain-learner --rank-cpu); --no-pin leaves it to the
        scheduler."""
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) < 2:
            self.fail("this test needs 2 CPUs (train.sh pins only when every rank gets one)")
        for pin in (True, False):
            with tempfile.TemporaryDirectory() as d:
                cfg, run, env = tiny_train_sh(d)
                p = subprocess.run([os.path.join(ROOT, "scripts", "train.sh"), "--learners", "2",
                                    "--actors", "2", "--steps", "4096", "--config", cfg,
                                    "--run-dir", run] + ([] if pin else ["--no-pin"]),
                                   capture_output=True, text=True, env=env, timeout=240)
                logs = [open(os.path.join(run, name)).read()
                        for name in ("learner.log", "learner-rank-1.log")]
                self.assertEqual(p.returncode, 0, p.stdout + p.stderr + logs[0][-2000:])
                said = "the ranks' update threads on CPUs %d %d" % (cpus[0], cpus[1])
                self.assertEqual(said in p.stdout, pin, p.stdout)
                for r in range(2):
                    moved = re.search(r"learner rank %d of 2: (\d+) of (\d+) updates moved their "
                                      r"last agent's thread to CPU %d" % (r, cpus[r]), logs[r])
                    if pin:
                        self.assertIsNotNone(moved, logs[r][-2000:])
                        # Every update trains both agents here, so every one moves a thread.
                        self.assertGreater(int(moved.group(1)), 0)
                        self.assertEqual(moved.group(1), moved.group(2))
                    else:
                        self.assertIsNone(moved)
                        self.assertNotIn("--rank-cpu", logs[r])

    def test_bad_arguments(self):
        sh = os.path.join(ROOT, "scripts", "reproduce.sh")
        p = subprocess.run([sh, "--runs", "0", "--steps", "10", "--out", "/tmp/x"], capture_output=True,
                           text=True)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--runs must be a positive integer", p.stderr)
        p = subprocess.run([sh, "--steps", "10"], capture_output=True, text=True)
        self.assertEqual(p.returncode, 2)
        p = subprocess.run([sh, "--bogus"], capture_output=True, text=True)
        self.assertEqual(p.returncode, 2)
        self.assertIn("unknown argument", p.stderr)


if __name__ == "__main__":
    unittest.main()
