#!/usr/bin/python3
"""Every script and binary answers -h/--help with its usage before it does any work.

For each scripts/*.sh, scripts/*.py, build/bin/{cotrain, cotrain-learner, cotrain-actor} and each
`cotrain` subcommand: `--help` (and `-h` for the scripts) exits 0, prints text that names the
program, and starts nothing: the package and build tools (apt-get, dpkg-query, cmake, make, ctest,
the compilers, pip) are shadowed on PATH by stubs that log every call and fail, and the log must
stay empty; the working directory (a fresh temporary one) and the repository root gain no file.

Run from the repository root: /usr/bin/python3 tests/tools/test_help.py (COTRAIN_BIN: the binaries).
"""
import glob
import os
import re
import subprocess
import tempfile
import unittest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
BIN = os.path.abspath(os.environ.get("COTRAIN_BIN", os.path.join(ROOT, "build", "bin")))
STUBS = ["apt-get", "apt", "dpkg", "dpkg-query", "cmake", "make", "gmake", "ctest", "ninja", "cc",
         "c++", "gcc", "g++", "clang", "clang++", "pip", "pip3"]


class HelpTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.stub_dir = os.path.join(self.tmp.name, "stubs")
        os.makedirs(self.stub_dir)
        self.log = os.path.join(self.tmp.name, "calls.log")
        for name in STUBS:
            path = os.path.join(self.stub_dir, name)
            with open(path, "w") as f:
                f.write("#!/bin/sh\necho \"%s $*\" >> '%s'\nexit 1\n" % (name, self.log))
            os.chmod(path, 0o755)
        self.env = dict(os.environ, PATH=self.stub_dir + os.pathsep + os.environ.get("PATH", ""),
                        COTRAIN_BIN=BIN)
        self.root_before = set(os.listdir(ROOT))

    def tearDown(self):
        self.tmp.cleanup()

    def check(self, argv, name):
        self.cwd = tempfile.mkdtemp(dir=self.tmp.name)  # a fresh one per call
        if os.path.exists(self.log):
            os.remove(self.log)
        p = subprocess.run(argv, cwd=self.cwd, env=self.env, capture_output=True, text=True,
                           timeout=60)
        what = " ".join(argv)
        self.assertEqual(p.returncode, 0, "%s: exit %d\n%s%s" % (what, p.returncode, p.stdout,
                                                                p.stderr))
        self.assertIn(name, p.stdout, "%s does not name the program:\n%s" % (what, p.stdout))
        self.assertNotIn("set -euo pipefail", p.stdout, "%s prints the script's code" % what)
        calls = open(self.log).read() if os.path.exists(self.log) else ""
        self.assertEqual(calls, "", "%s started work: %s" % (what, calls))
        self.assertEqual(os.listdir(self.cwd), [], "%s wrote into its working directory" % what)
        self.assertEqual(set(os.listdir(ROOT)) - self.root_before, set(),
                         "%s wrote into the repository root" % what)

    def test_every_script(self):
        scripts = sorted(glob.glob(os.path.join(ROOT, "scripts", "*.sh")) +
                         glob.glob(os.path.join(ROOT, "scripts", "*.py")))
        self.assertGreater(len(scripts), 20)
        for path in scripts:
            name = os.path.basename(path)
            runner = ["bash", path] if name.endswith(".sh") else ["/usr/bin/python3", path]
            for flag in ("--help", "-h"):
                with self.subTest(script=name, flag=flag):
                    self.check(runner + [flag], name)

    def test_every_binary_and_subcommand(self):
        cotrain = os.path.join(BIN, "cotrain")
        self.assertTrue(os.access(cotrain, os.X_OK), cotrain)
        for exe in ("cotrain", "cotrain-learner", "cotrain-actor"):
            with self.subTest(binary=exe):
                self.check([os.path.join(BIN, exe), "--help"], exe)
        top = subprocess.run([cotrain, "--help"], capture_output=True, text=True, timeout=60).stdout
        subcommands = re.findall(r"^  ([a-z][a-z-]*)\s", top.split("Subcommands:", 1)[1], re.M)
        self.assertIn("eval", subcommands)
        self.assertIn("exploit", subcommands)
        for sub in subcommands:
            with self.subTest(subcommand=sub):
                self.check([cotrain, sub, "--help"], sub)


if __name__ == "__main__":
    unittest.main()
