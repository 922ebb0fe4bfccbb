#!/usr/bin/python3
"""A run dir that fills up mid-run, on a real small filesystem (a tmpfs of a few hundred KiB).

For `cotrain train-local` and for the learner process (scripts/train.sh): the run stops with exit 1
and a clear error (no abort), keeps its last complete checkpoint, leaves no .tmp-* directory, and a
--resume after the filesystem is made larger finishes the run.

Needs root (mount); without it, or where mounting fails, it prints why and exits 77, which ctest
reports as skipped (SKIP_RETURN_CODE), never as passed.
"""

import os
import re
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.environ.get("COTRAIN_BIN", os.path.join(ROOT, "build", "bin"))
SKIP = 77

CONFIG = """\
train:
  num_envs: 8
  fragment_length: 64
  num_threads: 1
  checkpoint_every: 1
  checkpoint_max_failures: 2
  checkpoint_keep: 50
ppo:
  train_batch_size: 512
  sgd_minibatch_size: 256
  num_sgd_iter: 1
eval:
  every: 0
"""


def check(cond, what, out=""):
    if not cond:
        print("FAIL:", what)
        if out:
            print(out[-4000:])
        sys.exit(1)
    print("ok:", what)


def temporaries(run):
    d = os.path.join(run, "checkpoints")
    return [n for n in os.listdir(d) if n.startswith(".tmp-")] if os.path.isdir(d) else []


def complete_checkpoints(run):
    d = os.path.join(run, "checkpoints")
    if not os.path.isdir(d):
        return []
    return sorted(n for n in os.listdir(d)
                  if n.startswith("ckpt-") and os.path.exists(os.path.join(d, n, "COMPLETE")))


def case(name, mnt, first, resume, env=None):
    """first/resume: argv lists given the run dir; both must write into mnt."""
    run = os.path.join(mnt, name)
    p = subprocess.run(first(run), capture_output=True, text=True, timeout=600, env=env)
    out = p.stdout + p.stderr
    check(p.returncode == 1, f"{name}: a full disk ends the run with exit 1 (got {p.returncode})", out)
    check("internal error" not in out and "terminate called" not in out,
          f"{name}: no escaped exception", out)
    check("checkpoints in a row failed" in out, f"{name}: the error names the failing checkpoints",
          out)
    # The OS's reason, in the line that names the file that could not be written.
    check(re.search(r"cannot (write|create) '[^']*" + re.escape(name) + r"/checkpoints/[^']*'.*: "
                    r"No space left on device", out) is not None,
          f"{name}: the error names the file and says why (No space left on device)", out)
    check(temporaries(run) == [], f"{name}: no .tmp-* directory left: {temporaries(run)}")
    kept = complete_checkpoints(run)
    check(len(kept) >= 1, f"{name}: its complete checkpoints are kept: {kept}")
    subprocess.run(["mount", "-o", "remount,size=64m", mnt], check=True)
    p = subprocess.run(resume(run), capture_output=True, text=True, timeout=600, env=env)
    out = p.stdout + p.stderr
    check(p.returncode == 0, f"{name}: --resume after making room finishes (exit {p.returncode})",
          out)
    check(os.path.exists(os.path.join(run, "export", "target.pt")), f"{name}: exported")


def export_case(d, cfg, cotrain):
    """`cotrain export` onto a full disk: exit 1 naming the file and why, no .pt.tmp-* left."""
    run = os.path.join(d, "export-run")
    p = subprocess.run([cotrain, "train-local", "--quiet", "--config", cfg, "--steps", "512",
                        "--run-dir", run], capture_output=True, text=True, timeout=600)
    check(p.returncode == 0, "export: a one-iteration run to export from", p.stdout + p.stderr)
    mnt = os.path.join(d, "mnt-export")
    os.mkdir(mnt)
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16k", "tmpfs", mnt],
                       capture_output=True, text=True)
    check(m.returncode == 0, "export: mount a 16 KiB tmpfs", m.stderr)
    try:
        out_dir = os.path.join(mnt, "export")
        p = subprocess.run([cotrain, "export", "--checkpoint", run, "--out-dir", out_dir],
                           capture_output=True, text=True, timeout=600)
        out = p.stdout + p.stderr
        check(p.returncode == 1, f"export: a full disk is exit 1 (got {p.returncode})", out)
        check("No space left on device" in out, "export: the error says why", out)
        left = [n for n in os.listdir(out_dir) if ".tmp" in n] if os.path.isdir(out_dir) \
            else []
        check(left == [], f"export: no partial .pt.tmp-* left behind: {left}", out)
    finally:
        subprocess.run(["umount", mnt], check=False)


def main():
    if os.geteuid() != 0:
        print("skipped: mounting a tmpfs needs root")
        return SKIP
    with tempfile.TemporaryDirectory() as d:
        cfg = os.path.join(d, "small.yaml")
        with open(cfg, "w") as f:
            f.write(CONFIG)
        size = "320k"
        steps = "12288"  # 24 iterations, a checkpoint each: far more than the tmpfs holds
        cotrain = os.path.join(BIN, "cotrain")
        env = dict(os.environ, COTRAIN_BUILD_DIR=os.path.dirname(BIN), COTRAIN_SKIP_BUILD="1")
        train = os.path.join(ROOT, "scripts", "train.sh")

        def local(run, resume):
            args = [cotrain, "train-local", "--quiet", "--config", cfg, "--steps", steps,
                    "--run-dir", run]
            return args + ["--resume"] if resume else args

        def service(run, resume):
            # The learner's log is on the full tmpfs too; its errors reach train.sh's output
            # through the tee all the same.
            args = [train, "--config", cfg, "--steps", steps]
            return args + (["--resume", run] if resume else ["--run-dir", run])

        for name, make in (("train-local", local), ("learner", service)):
            mnt = os.path.join(d, "mnt-" + name)  # a fresh small tmpfs for each case
            os.mkdir(mnt)
            m = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=" + size, "tmpfs", mnt],
                               capture_output=True, text=True)
            if m.returncode != 0:
                print("skipped: cannot mount a tmpfs here:", m.stderr.strip())
                return SKIP
            try:
                case(name, mnt, lambda run: make(run, False), lambda run: make(run, True), env)
            finally:
                subprocess.run(["umount", mnt], check=False)
        export_case(d, cfg, cotrain)
    print("disk full: all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
