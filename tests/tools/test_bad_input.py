#!/usr/bin/python3
"""The bad-input table: every bad invocation a user may type, and what it must get.

Each row is a program (a binary of build/bin), its arguments, the expected exit code and a regular
expression the one-line error must match. For every row the test runs the program in a fresh
temporary directory and checks:
  * the exit code;
  * stderr is exactly one line, `PROGRAM: error: ...` (`cotrain SUB: error: ...` for a
    sub-command of cotrain), and matches the row's pattern;
  * no LibTorch or C++ backtrace ("frame #", "Exception raised from") and no gRPC log line;
  * nothing was left behind: the directory holds only the row's input files afterwards;
  * it returned quickly (nothing was started): within the row's time limit.
docs/reliability.md ("Bad input: what each invocation gets") lists the same table.

Usage: test_bad_input.py [--list]   (COTRAIN_BIN: the binaries, default build/bin)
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
    ("cotrain", ["eval", "--observer", "p"], 2, r"--target is required"),
    ("cotrain", ["export", "--checkpoint", "nowhere", "--out-dir", "out"], 2, r"nowhere"),
    ("cotrain", ["train-local", "--run-dir", "run", "--config", "missing.yaml"], 2,
     r"cannot read config file 'missing.yaml'"),
]

BACKTRACE = re.compile(r"frame #|Exception raised from|terminate called|Aborted|chttp2|E\d{4} ")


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
    """`cotrain eval` for a cotrain sub-command, else the binary's name."""
    if prog == "cotrain" and args and not args[0].startswith("-"):
        known = {"eval", "rollout", "export", "train-local", "exploit", "bench"}
        if args[0] in known:
            if args[0] == "bench" and len(args) > 1 and args[1] in {"env", "learner", "rollout",
                                                                    "allreduce"}:
                return "cotrain bench " + args[1]
            return "cotrain " + args[0]
    return prog


def run_row(row, policies):
    prog, args, code, pattern = row[:4]
    limit = row[4] if len(row) > 4 else QUICK_S
    problems = []
    with tempfile.TemporaryDirectory(prefix="bad_input_") as d:
        for name, text in FILES.items():
            data = policies[name] if text is None else text.encode()
            with open(os.path.join(d, name), "wb") as f:
                f.write(data)
        before = sorted(os.listdir(d))
        env = dict(os.environ)
        env.pop("COTRAIN_TOKEN", None)
        start = time.monotonic()
        try:
            r = subprocess.run([os.path.join(BIN, prog)] + args, cwd=d, capture_output=True,
                               text=True, timeout=60, env=env)
        except subprocess.TimeoutExpired:
            return ["did not return within 60 s (it started work)"]
        elapsed = time.monotonic() - start
        after = sorted(os.listdir(d))
        left = [n for n in after if n not in before]
        if left:
            problems.append("left behind: " + ", ".join(left))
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
    if "--list" in sys.argv:
        for row in ROWS:
            print("%s %s -> exit %d, /%s/" % (row[0], " ".join(row[1]), row[2], row[3]))
        return 0
    work = tempfile.mkdtemp(prefix="bad_input_policies_")
    try:
        policies = make_policies(work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    failed = 0
    for row in ROWS:
        problems = run_row(row, policies)
        what = "%s %s" % (row[0], " ".join(row[1]))
        if problems:
            failed += 1
            print("FAIL: %s\n  %s" % (what, "\n  ".join(problems)))
        else:
            print("ok: %s" % what)
    problems = distinct_seeds()
    if problems:
        failed += 1
        print("FAIL: actors without --seed\n  " + "\n  ".join(problems))
    else:
        print("ok: actors without --seed take distinct seeds and log them")
    print("%d of %d rows passed" % (len(ROWS) - min(failed, len(ROWS)), len(ROWS)))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
