#!/usr/bin/python3
"""The bad-input table: every bad invocation a user may type, and what it must get.

Each row is a program (a binary of build/bin, or `scripts/NAME` of the repository), its arguments,
the expected exit code and a regular expression the one-line error must match. For every row the
test runs the program in a fresh temporary directory ("{d}" in an argument is that directory: the
shell scripts run from the repository root) and checks:
  * the exit code;
  * stderr is exactly one line, `PROGRAM: error: ...` (`cotrain SUB: error: ...` for a
    sub-command of cotrain, `NAME: error: ...` for scripts/NAME), and matches the row's pattern;
  * no LibTorch or C++ backtrace ("frame #", "Exception raised from"), no gRPC log line, no Python
    traceback and no bash error ("unbound variable", "line N:");
  * nothing was left behind: the directory holds only the row's input files afterwards, and the
    repository root and its runs/ gained nothing;
  * nothing was installed or built: the scripts run with COTRAIN_SKIP_BUILD=1 and with the package
    and build tools (apt-get, dpkg-query, cmake, make, ctest, the compilers, pip, openssl)
    shadowed on PATH by stubs that log every call and fail; the log must stay empty;
  * it returned quickly (nothing was started): within the row's time limit.
docs/reliability.md ("Bad input: what each invocation gets") lists the same table.

Usage: test_bad_input.py [--list] [--only TEXT]   (COTRAIN_BIN: the binaries, default build/bin;
       --only: the rows whose program or arguments contain TEXT)
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.abspath(os.environ.get("COTRAIN_BIN", os.path.join(ROOT, "build", "bin")))
STUBS = ["apt-get", "apt", "dpkg", "dpkg-query", "cmake", "make", "gmake", "ctest", "ninja", "cc",
         "c++", "gcc", "g++", "clang", "clang++", "pip", "pip3", "openssl"]
QUICK_S = 8.0  # generous for a loaded 2-core machine; a started run takes far longer

TINY = """\
train:
  num_envs: 8
  fragment_length: 64
  num_threads: 1
  total_steps: 512
ppo:
  train_batch_size: 512
  sgd_minibatch_size: 256
  num_sgd_iter: 1
eval:
  every: 0
"""

# Input files a row may name (written into its temporary directory before the run).
FILES = {
    "neg_steps.yaml": "train:\n  total_steps: -5\n",
    "zero_steps.yaml": "train:\n  total_steps: 0\n",
    "dup_key.yaml": "train:\n  total_steps: 100\n  num_envs: 8\n  total_steps: 200\n",
    "dup_section.yaml": "baselines:\n  k_observer: 1.0\nenv:\n  fov: 1.4\nbaselines:\n"
                        "  k_observer: 2.0\n",
    "dup_nested.yaml": "env:\n  observer:\n    speed: 50\n    speed: 60\n",
    "text.pt": "this is not a TorchScript archive\n",
    "truncated.pt": None,  # the first 300 bytes of a real export (made below)
    "target.pt": None,     # a real export of the target (made below)
    "observer.pt": None,
    "metrics.csv": "iteration,env_steps,observer_return\n1,100,1.0\n",
    "trace.csv": "episode,t\n0,0\n",
    "results.json": "{}\n",
}

# (program, args, exit code, pattern of the one-line message[, time limit s]); "{target.pt}" etc.
# name the input files above.
ROWS = [
    # 1. counts: zero and negative step budgets, in flags and in configs
    ("cotrain", ["train-local", "--steps", "-5", "--run-dir", "run"], 2,
     r"--steps: must be at least 1, got -5"),
    ("cotrain", ["train-local", "--steps", "0", "--run-dir", "run"], 2,
     r"--steps: must be at least 1, got 0"),
    ("cotrain-learner", ["--steps", "0", "--run-dir", "run"], 2, r"--steps: must be at least 1, got 0"),
    ("cotrain-learner", ["--steps", "-3", "--run-dir", "run"], 2, r"--steps: must be at least 1, got -3"),
    ("cotrain", ["train-local", "--config", "neg_steps.yaml", "--run-dir", "run"], 2,
     r"neg_steps.yaml: key 'train.total_steps' = -5 is out of range: it must be at least 1$"),
    ("cotrain-learner", ["--config", "zero_steps.yaml", "--run-dir", "run"], 2,
     r"key 'train.total_steps' = 0 is out of range: it must be at least 1$"),
    ("cotrain", ["eval", "--observer", "p", "--target", "p", "--episodes", "0"], 2,
     r"--episodes must be at least 1"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--envs", "0"], 2, r"--envs"),
    # 2. duplicate keys anywhere in a config
    ("cotrain", ["train-local", "--config", "dup_key.yaml", "--run-dir", "run"], 2,
     r"dup_key.yaml: duplicate key 'train.total_steps' \(line 4; first on line 2\)"),
    ("cotrain", ["train-local", "--config", "dup_section.yaml", "--run-dir", "run"], 2,
     r"dup_section.yaml: duplicate key 'baselines' \(line 5; first on line 1\)"),
    ("cotrain-learner", ["--config", "dup_nested.yaml", "--run-dir", "run"], 2,
     r"duplicate key 'env.observer.speed' \(line 4; first on line 3\)"),
    ("cotrain", ["eval", "--observer", "p", "--target", "p", "--config", "dup_section.yaml"], 2,
     r"duplicate key 'baselines'"),
    # 3. the actor's learner address, give-up time and seed; eval's seed
    ("cotrain-actor", ["--learner", "127.0.0.1:99999", "--give-up-after", "1"], 2,
     r"--learner '127.0.0.1:99999': the port must be a number in \[0, 65535\]"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1,127.0.0.1:http"], 2,
     r"--learner '127.0.0.1:http': the port must be a number"),
    ("cotrain-actor", ["--learner", "1.2.3.4.5:50051"], 2, r"'1.2.3.4.5' is not an IPv4 address"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--give-up-after", "-1"], 2,
     r"--give-up-after: must be at least 0, got -1"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--seed", "-1"], 2,
     r"--seed: must be a whole number 0 or more, got -1"),
    ("cotrain", ["eval", "--observer", "p", "--target", "p", "--seed", "-1"], 2,
     r"--seed: must be a whole number 0 or more, got -1"),
    ("cotrain", ["rollout", "--observer", "p", "--target", "p", "--seed", "-2", "--trace", "t.csv"],
     2, r"--seed: must be a whole number 0 or more, got -2"),
    # nothing listens on port 1: --give-up-after 1 is kept (exit 3), not one 5 s Hello deadline
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--give-up-after", "1"], 3,
     r"no learner at 127.0.0.1:1 for 1\.\d s \(--give-up-after\); exit 3", 4.0),
    # 4. policy files: not TorchScript, truncated, the other agent's
    ("cotrain", ["eval", "--observer", "ts:text.pt", "--target", "p"], 2,
     r"cannot use 'text.pt' as the observer's TorchScript policy: "),
    ("cotrain", ["eval", "--observer", "p", "--target", "ts:truncated.pt"], 2,
     r"cannot use 'truncated.pt' as the target's TorchScript policy: "),
    ("cotrain", ["eval", "--observer", "ts:missing.pt", "--target", "p"], 2,
     r"'missing.pt' does not exist"),
    ("cotrain", ["eval", "--observer", "ts:target.pt", "--target", "p"], 2,
     r"'target.pt' is the target's policy \(its meta.json says agent: target\), "
     r"not the observer's"),
    ("cotrain", ["rollout", "--observer", "p", "--target", "ts:observer.pt", "--trace", "t.csv"], 2,
     r"'observer.pt' is the observer's policy \(its meta.json says agent: observer\), "
     r"not the target's"),
    ("cotrain", ["eval", "--observer", "ckpt:nowhere", "--target", "p"], 2, r"nowhere"),
    # 5. unknown sub-commands
    ("cotrain", ["frobnicate"], 2,
     r"^cotrain: error: unknown subcommand 'frobnicate' \(valid: .*train-local.*eval.*\)"),
    ("cotrain", ["bench", "frobnicate"], 2,
     r"^cotrain bench: error: unknown subcommand 'frobnicate' \(valid: .*env.*\)"),
    ("cotrain", [], 2, r"^cotrain: error: a subcommand is required \(valid: .*\)"),
    # 6. listen and metrics addresses: one rule, checked before anything starts
    ("cotrain-learner", ["--insecure", "--listen", "1.2.3.4.5:50051", "--run-dir", "run"], 2,
     r"--listen '1.2.3.4.5:50051': '1.2.3.4.5' is not an IPv4 address"),
    ("cotrain-learner", ["--listen", "1.2.3.4.5:50051", "--run-dir", "run"], 2,
     r"--listen '1.2.3.4.5:50051': '1.2.3.4.5' is not an IPv4 address"),
    ("cotrain-learner", ["--listen", "127.0.0.1:65536", "--run-dir", "run"], 2,
     r"--listen '127.0.0.1:65536': the port must be a number in \[0, 65535\]"),
    ("cotrain-learner", ["--listen", "no_such_host!:1", "--run-dir", "run"], 2,
     r"'no_such_host!' is not a host name"),
    ("cotrain-learner", ["--metrics-addr", "1.2.3.4.5:9100", "--run-dir", "run"], 2,
     r"--metrics-addr '1.2.3.4.5:9100': '1.2.3.4.5' is not an IPv4 address"),
    ("cotrain-learner", ["--metrics-addr", "127.0.0.1:99999", "--run-dir", "run"], 2,
     r"--metrics-addr '127.0.0.1:99999': the port must be a number in \[0, 65535\]"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--metrics-addr", "localhost:99999"], 2,
     r"--metrics-addr 'localhost:99999': the port must be a number in \[0, 65535\]"),
    # 8. one format for every error, CLI11's own included
    ("cotrain-learner", ["--frobnicate", "--run-dir", "run"], 2, r"--frobnicate"),
    ("cotrain-learner", [], 2, r"--run-dir is required"),
    ("cotrain-actor", [], 2, r"--learner is required"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--token", "x"], 2, r"--token is not accepted"),
    ("cotrain-actor", ["--learner", "127.0.0.1:1", "--tls-ca", "nothing.pem"], 2, r"nothing.pem"),
    ("cotrain-learner", ["--config", "missing.yaml", "--run-dir", "run"], 2,
     r"cannot read config file 'missing.yaml'"),
    ("cotrain-learner", ["--tls-cert", "c.pem", "--run-dir", "run"], 2,
     r"--tls-cert given without --tls-key"),
    ("cotrain-learner", ["--world-size", "2", "--run-dir", "run"], 2, r"needs --rendezvous"),
    ("cotrain-learner", ["--world-size", "2", "--rendezvous", "127.0.0.1:0", "--run-dir", "run"], 2,
     r"--rendezvous '127.0.0.1:0': give rank 0's HOST and a PORT of 1-65535"),
    ("cotrain-learner", ["--world-size", "2", "--rendezvous", ":29500", "--run-dir", "run"], 2,
     r"--rendezvous ':29500': give rank 0's HOST and a PORT of 1-65535"),
    ("cotrain-learner", ["--world-size", "2", "--rendezvous", "1.2.3.4.5:29500", "--run-dir",
                         "run"], 2, r"--rendezvous '1.2.3.4.5:29500': '1.2.3.4.5' is not an IPv4"),
    ("cotrain", ["eval", "--observer", "p"], 2, r"--target is required"),
    ("cotrain", ["export", "--checkpoint", "nowhere", "--out-dir", "out"], 2, r"nowhere"),
    ("cotrain", ["train-local", "--run-dir", "run", "--config", "missing.yaml"], 2,
     r"cannot read config file 'missing.yaml'"),
    # 10. the scripts (issue 35): the same rule, `NAME: error: WHAT`, before anything is installed,
    # built, started or created (train.sh writes runs/<time>/ of the repository by default)
    ("scripts/train.sh", ["--steps", "-5"], 2,
     r"--steps must be a whole number at least 1, got '-5'"),
    ("scripts/train.sh", ["--steps", "0"], 2,
     r"--steps must be a whole number at least 1, got '0'"),
    ("scripts/train.sh", ["--steps"], 2, r"--steps needs a value"),
    ("scripts/train.sh", ["--frob"], 2, r"unknown argument '--frob' \(see train.sh --help\)$"),
    ("scripts/train.sh", ["--actors", "0"], 2,
     r"--actors must be a whole number at least 1, got '0'"),
    ("scripts/train.sh", ["--learners", "2"], 2,
     r"--actors 1 < --learners 2: every learner rank needs an actor"),
    ("scripts/train.sh", ["--seed", "-1"], 2, r"--seed must be a whole number 0 or more, got '-1'"),
    ("scripts/train.sh", ["--envs-per-actor", "-2"], 2, r"--envs-per-actor must be a whole number"),
    ("scripts/train.sh", ["--config", "{d}/dup_key.yaml"], 2,
     r"dup_key.yaml: duplicate key 'train.total_steps' \(line 4; first on line 2\)$"),
    ("scripts/train.sh", ["--config", "{d}/neg_steps.yaml"], 2,
     r"neg_steps.yaml: key 'train.total_steps' = -5 is out of range"),
    ("scripts/train.sh", ["--config", "{d}/missing.yaml"], 2,
     r"config file '.*missing.yaml' not found"),
    ("scripts/train.sh", ["--resume", "{d}/nowhere"], 2,
     r"--resume: run dir '.*nowhere' does not exist"),
    ("scripts/reproduce.sh", ["--runs", "0"], 2, r"--runs must be a positive integer, got '0'"),
    ("scripts/reproduce.sh", ["--runs"], 2, r"--runs needs a value"),
    ("scripts/reproduce.sh", ["--frob"], 2, r"unknown argument '--frob'"),
    ("scripts/reproduce.sh", ["--steps", "10"], 2,
     r"missing the required option\(s\) --runs --out"),
    ("scripts/reproduce.sh", ["--runs", "1", "--steps", "-5", "--out", "{d}/out"], 2,
     r"--steps must be a positive integer, got '-5'"),
    ("scripts/reproduce.sh", ["--runs", "1", "--steps", "10", "--out", "{d}/out",
                              "--trainer", "x"], 2,
     r"--trainer must be auto, service or local, got 'x'"),
    ("scripts/reproduce.sh", ["--runs", "1", "--steps", "10", "--out", "{d}/out", "--config",
                              "{d}/dup_key.yaml"], 2,
     r"dup_key.yaml: duplicate key 'train.total_steps'"),
    ("scripts/reproduce.sh", ["--runs", "1", "--steps", "10", "--out", "{d}/out",
                              "--exploit-config", "{d}/zero_steps.yaml"], 2,
     r"--exploit-config: .*zero_steps.yaml: key 'train.total_steps' = 0 is out of range"),
    ("scripts/sweep.sh", ["--seeds", "3"], 2,
     r"missing the required option\(s\) --configs --steps --out \(see sweep.sh --help\)$"),
    ("scripts/sweep.sh", ["--seeds"], 2, r"--seeds needs a value"),
    ("scripts/sweep.sh", ["--frob"], 2, r"unknown argument '--frob'"),
    ("scripts/sweep.sh", ["--configs", "{d}/dup_key.yaml", "--seeds", "1", "--steps", "10", "--out",
                          "{d}/out"], 2,
     r"config '.*dup_key.yaml' does not load: .*duplicate key 'train.total_steps'"),
    ("scripts/sweep.sh", ["--configs", "configs/default.yaml", "--seeds", "1", "--steps", "10",
                          "--out", "{d}/out", "--exploit-steps", "-5"], 2,
     r"--exploit-steps must be a non-negative integer, got '-5'"),
    ("scripts/soak.sh", [], 2, r"MINUTES is required"),
    ("scripts/soak.sh", ["0"], 2, r"MINUTES must be a number in \(0, 1440\], got '0'"),
    ("scripts/soak.sh", ["1", "--actors", "0"], 2,
     r"--actors must be a positive integer \(no leading zeros\), got '0'"),
    ("scripts/soak.sh", ["1", "--frob"], 2, r"unknown argument '--frob'"),
    ("scripts/soak.sh", ["1", "--envs"], 2, r"--envs needs a value"),
    ("scripts/scaling.sh", ["--steps", "0", "--out", "{d}/out"], 2,
     r"--steps must be a whole number at least 1, got '0'"),
    ("scripts/scaling.sh", ["--actors", "1 -2", "--out", "{d}/out"], 2,
     r"--actors \(each count\) must be a whole number at least 1, got '-2'"),
    ("scripts/scaling.sh", ["--frob"], 2, r"unknown argument '--frob'"),
    ("scripts/scaling.sh", ["--config", "{d}/missing.yaml", "--out", "{d}/out"], 2,
     r"config file '.*missing.yaml' not found"),
    ("scripts/fuzz.sh", ["-5"], 2, r"SECONDS must be a whole number at least 1, got '-5'"),
    ("scripts/fuzz.sh", ["0"], 2, r"SECONDS must be a whole number at least 1, got '0'"),
    ("scripts/fuzz.sh", ["--frob"], 2, r"unknown option '--frob'"),
    ("scripts/fuzz.sh", ["--build-only", "5"], 2, r"--build-only takes no further argument"),
    ("scripts/cluster_test.sh", ["--steps", "-5"], 2,
     r"--steps must be a whole number at least 1, got '-5'"),
    ("scripts/cluster_test.sh", ["--cut"], 2, r"--cut needs a value"),
    ("scripts/cluster_test.sh", ["--frob"], 2, r"unknown argument '--frob'"),
    ("scripts/stress_suite.sh", ["0"], 2, r"RUNS must be a whole number at least 1, got '0'"),
    ("scripts/stress_suite.sh", ["--frob"], 2, r"unknown option '--frob'"),
    ("scripts/make_certs.sh", [], 2, r"OUT_DIR is required"),
    ("scripts/make_certs.sh", ["{d}/out", "--frob"], 2, r"unknown option '--frob'"),
    ("scripts/make_certs.sh", ["{d}/out", "--days", "0"], 2,
     r"--days must be a positive integer, got '0'"),
    ("scripts/make_certs.sh", ["{d}/out", "--ips", "300.1.1.1"], 2,
     r"--ips: '300.1.1.1' is not an IPv4 address"),
    ("scripts/build.sh", ["frob"], 2, r"'frob' is not a cmake option"),
    ("scripts/test.sh", ["--sanitize", "frob"], 2,
     r"--sanitize takes no further argument, got 'frob'"),
    ("scripts/sweep_table.py", [], 2, r"the following arguments are required: dirs"),
    ("scripts/sweep_table.py", ["--frob", "{d}"], 2, r"unrecognized arguments: --frob"),
    ("scripts/sweep_k8s.py", ["--out", "{d}/job.yaml", "--seeds", "0", "--steps", "1",
                              "--first-seed", "1", "--name", "n", "--claim", "c",
                              "--namespace", "s",
                              "--parallelism", "1", "a={d}/dup_key.yaml"], 2,
     r"argument --seeds: must be a whole number at least 1, got '0'"),
    ("scripts/repro_curve.py", ["--run", "{d}", "--bin", "{d}", "--episodes", "0"], 2,
     r"argument --episodes: must be a whole number at least 1, got '0'"),
    ("scripts/repro_aggregate.py", ["--out", "{d}/out", "bad"], 2,
     r"expected NAME=EVAL.json, got 'bad'"),
    ("scripts/repro_compare.py", [], 2, r"the following arguments are required: --results"),
    ("scripts/plot_training_curve.py", ["--out", "{d}/x.png", "--points", "0",
                                        "{d}/metrics.csv"], 2,
     r"argument --points: must be a whole number at least 1, got '0'"),
    ("scripts/plot_episode.py", ["--trace", "{d}/trace.csv", "--out", "{d}/x.png", "--every",
                                 "-1"], 2,
     r"argument --every: must be a whole number at least 1, got '-1'"),
    ("scripts/plot_crossplay.py", ["--results", "{d}/results.json"], 2,
     r"the following arguments are required: --out"),
    ("scripts/sweep_compare.py", ["{d}/results.json"], 2,
     r"the following arguments are required: b"),
    ("scripts/explain.py", ["frob"], 2, r"argument cmd: invalid choice: 'frob'"),
    ("scripts/explain.py", ["tree", "--policy", "{d}/observer.pt", "--out", "{d}/out",
                              "--grid", "1"], 2,
     r"--grid and --grid-angle need at least 2 points"),
    ("scripts/explain.py", ["tree", "--policy", "{d}/text.pt", "--out", "{d}/out"], 2,
     r"cannot use '.*text.pt' as a TorchScript policy: "),
    ("scripts/explain.py", ["saliency", "--policy", "{d}/truncated.pt", "--trace", "{d}/trace.csv",
                            "--out", "{d}/out"], 2,
     r"cannot use '.*truncated.pt' as a TorchScript policy: "),
    # what a script finds wrong in its input data keeps exit 1, in the same one-line format
    ("scripts/sweep_table.py", ["{d}/nowhere"], 1, r"nowhere/results.json"),
    ("scripts/plot_crossplay.py", ["--results", "{d}/text.pt", "--out", "{d}/x.png"], 1,
     r"Expecting value"),
    ("scripts/plot_training_curve.py", ["--out", "{d}/x.png", "{d}/trace.csv"], 1,
     r"trace.csv: needs the column env_steps"),
    ("scripts/bench_learner.py", ["--updates", "-5"], 2,
     r"argument --updates: must be a whole number at least 1, got '-5'"),
    ("scripts/robustness_table.py", [], 2, r"expected one argument, ROOT"),
    ("scripts/robustness_table.py", ["{d}/nowhere"], 2, r"'.*nowhere' is not a directory"),
    ("scripts/scripted_targets.py", [], 2, r"expected one argument, the output directory"),
    ("scripts/exploit_transfer.py", ["{d}"], 2, r"needs at least two RUN_DIRs"),
    ("scripts/exploit_transfer.py", ["{d}/nowhere", "{d}"], 2, r"'.*nowhere' is not a directory"),
    ("scripts/exploit_transfer.py", ["{d}", "{d}"], 2,
     r"is not a run attacked by cotrain exploit: no .*exploit.json"),
    ("scripts/exploit_transfer.py", ["--episodes", "0", "{d}", "{d}"], 2,
     r"argument --episodes: must be a whole number at least 1, got '0'"),
    ("scripts/check_manifests.py", ["--frob"], 2, r"unrecognized arguments: --frob"),
]

BACKTRACE = re.compile(r"frame #|Exception raised from|terminate called|Aborted|chttp2|E\d{4} |"
                       r"Traceback \(most recent call last\)|unbound variable|: line \d+: ")


def make_policies(work):
    """A real observer.pt and target.pt (a one-iteration train-local) and a truncated copy."""
    with open(os.path.join(work, "tiny.yaml"), "w") as f:
        f.write(TINY)
    r = subprocess.run([os.path.join(BIN, "cotrain"), "train-local", "--config", "tiny.yaml",
                        "--run-dir", "run", "--quiet"], cwd=work, capture_output=True, text=True,
                       timeout=600)
    if r.returncode != 0:
        print("FAIL: making the policies:", r.stderr[-2000:])
        sys.exit(1)
    out = {}
    for agent in ("observer", "target"):
        with open(os.path.join(work, "run", "export", agent + ".pt"), "rb") as f:
            out[agent + ".pt"] = f.read()
    out["truncated.pt"] = out["target.pt"][:300]
    return out


def prog_name(prog, args):
    """`cotrain eval` for a cotrain sub-command, the file name for scripts/NAME, else the binary's
    name."""
    if prog.startswith("scripts/"):
        return os.path.basename(prog)
    if prog == "cotrain" and args and not args[0].startswith("-"):
        known = {"eval", "rollout", "export", "train-local", "exploit", "bench"}
        if args[0] in known:
            if args[0] == "bench" and len(args) > 1 and args[1] in {"env", "learner", "rollout",
                                                                    "allreduce"}:
                return "cotrain bench " + args[1]
            return "cotrain " + args[0]
    return prog


def make_stubs(d):
    """Stubs of the package and build tools in d/stubs, each logging its call to d/calls.log."""
    stubs, log = os.path.join(d, "stubs"), os.path.join(d, "calls.log")
    os.makedirs(stubs)
    for name in STUBS:
        path = os.path.join(stubs, name)
        with open(path, "w") as f:
            f.write("#!/bin/sh\necho \"%s $*\" >> '%s'\nexit 1\n" % (name, log))
        os.chmod(path, 0o755)
    return stubs, log


def repo_state():
    """What the repository root and its runs/ hold (a script must add nothing to either)."""
    runs = os.path.join(ROOT, "runs")
    return (set(os.listdir(ROOT)),
            set(os.listdir(runs)) if os.path.isdir(runs) else set())


def command(prog, args, d):
    """The argv of a row: a binary of BIN, or scripts/NAME of the repository ({d}: the row's
    directory)."""
    args = [a.replace("{d}", d) for a in args]
    if not prog.startswith("scripts/"):
        return [os.path.join(BIN, prog)] + args
    path = os.path.join(ROOT, prog)
    return (["/usr/bin/python3", path] if prog.endswith(".py") else [path]) + args


def run_row(row, policies, tools):
    prog, args, code, pattern = row[:4]
    limit = row[4] if len(row) > 4 else QUICK_S
    problems = []
    stubs, log = tools
    if os.path.exists(log):
        os.remove(log)
    repo_before = repo_state()
    with tempfile.TemporaryDirectory(prefix="bad_input_") as d:
        for name, text in FILES.items():
            data = policies[name] if text is None else text.encode()
            with open(os.path.join(d, name), "wb") as f:
                f.write(data)
        before = sorted(os.listdir(d))
        env = dict(os.environ)
        env.pop("COTRAIN_TOKEN", None)
        if prog.startswith("scripts/"):
            env.update(COTRAIN_SKIP_BUILD="1", COTRAIN_BIN=BIN,
                       COTRAIN_BUILD_DIR=os.path.dirname(BIN),
                       PATH=stubs + os.pathsep + env.get("PATH", ""))
        start = time.monotonic()
        try:
            # A new session: a script that started work is stopped as a whole at the timeout.
            p = subprocess.Popen(command(prog, args, d), cwd=d, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True, env=env,
                                 start_new_session=True)
            out, err = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, 9)
            p.communicate()
            return ["did not return within 60 s (it started work)"]
        r = subprocess.CompletedProcess(p.args, p.returncode, out, err)
        elapsed = time.monotonic() - start
        after = sorted(os.listdir(d))
        left = [n for n in after if n not in before]
        if left:
            problems.append("left behind: " + ", ".join(left))
    repo_after = repo_state()
    added = sorted(repo_after[0] - repo_before[0]) + \
        ["runs/" + n for n in sorted(repo_after[1] - repo_before[1])]
    if added:
        problems.append("left behind in the repository: " + ", ".join(added))
    calls = open(log).read().strip() if os.path.exists(log) else ""
    if calls:
        problems.append("installed or built: " + calls.replace("\n", "; ")[:300])
    if r.returncode != code:
        problems.append("exit %d, expected %d" % (r.returncode, code))
    lines = r.stderr.splitlines()
    name = prog_name(prog, args)
    if len(lines) != 1:
        problems.append("%d lines on stderr, expected 1" % len(lines))
    head = re.compile("^" + re.escape(name) + ": error: ")
    if not lines or not head.search(lines[0]):
        problems.append("the message does not start with '%s: error: '" % name)
    if not lines or not re.search(pattern, lines[0]):
        problems.append("the message does not match /%s/" % pattern)
    if BACKTRACE.search(r.stderr):
        problems.append("a backtrace or foreign log line on stderr")
    if elapsed > limit:
        problems.append("took %.1f s (limit %.1f s): it started work" % (elapsed, limit))
    if problems:
        problems.append("stderr: " + r.stderr.strip()[:1500])
    return problems


def distinct_seeds():
    """Item 9 of issue 35: actors started without --seed each take a seed of their own, logged."""
    seeds = []
    for _ in range(2):
        r = subprocess.run([os.path.join(BIN, "cotrain-actor"), "--learner", "127.0.0.1:1",
                            "--give-up-after", "0.3", "--name", "a"], capture_output=True,
                           text=True, timeout=60)
        m = re.search(r"no --seed given; using seed (\d+)", r.stdout)
        if r.returncode != 3 or not m:
            return ["an actor without --seed: exit %d, no 'using seed N' line: %s" %
                    (r.returncode, (r.stdout + r.stderr)[-800:])]
        seeds.append(m.group(1))
    return [] if seeds[0] != seeds[1] else ["two actors without --seed both used seed " + seeds[0]]


def main():
    rows = ROWS
    if "--only" in sys.argv:
        text = sys.argv[sys.argv.index("--only") + 1]
        rows = [row for row in ROWS if text in row[0] or text in " ".join(row[1])]
    if "--list" in sys.argv:
        for row in rows:
            print("%s %s -> exit %d, /%s/" % (row[0], " ".join(row[1]), row[2], row[3]))
        return 0
    work = tempfile.mkdtemp(prefix="bad_input_policies_")
    try:
        policies = make_policies(work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    failed = 0
    tools_dir = tempfile.mkdtemp(prefix="bad_input_tools_")
    try:
        tools = make_stubs(tools_dir)
        for row in rows:
            problems = run_row(row, policies, tools)
            what = "%s %s" % (row[0], " ".join(row[1]))
            if problems:
                failed += 1
                print("FAIL: %s\n  %s" % (what, "\n  ".join(problems)), flush=True)
            else:
                print("ok: %s" % what, flush=True)
    finally:
        shutil.rmtree(tools_dir, ignore_errors=True)
    problems = distinct_seeds()
    if problems:
        failed += 1
        print("FAIL: actors without --seed\n  " + "\n  ".join(problems))
    else:
        print("ok: actors without --seed take distinct seeds and log them")
    print("%d of %d rows passed" % (len(rows) - min(failed, len(rows)), len(rows)))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
