#!/usr/bin/python3
"""Loads a policy exported by cotrain (RUN/export/observer.pt or target.pt) with torch.jit.load,
prints what its meta.json says on stderr, then reads observations from stdin, one per line as
comma-separated numbers (observation_dim of them, in the order of meta.json's observation_names),
and prints the policy's deterministic action for each, clamp(mean, -1, 1), one per line ("%.9g").

Usage: /usr/bin/python3 examples/load_policy.py FILE.pt [--expect-agent observer|target] < obs.csv

Needs Debian's python3-torch only. Exit 0 done; 1 the file cannot be loaded; 2 bad arguments or
input, each with one line "load_policy.py: error: WHAT" on stderr. examples/load_policy.cc is the
same program in C++.
"""
import argparse
import json
import sys

import torch


def fail(code, what):
    print("load_policy.py: error: " + what, file=sys.stderr)
    sys.exit(code)


def main():
    ap = argparse.ArgumentParser(prog="load_policy.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="an exported policy, e.g. runs/NAME/export/observer.pt")
    ap.add_argument("--expect-agent", choices=["observer", "target"])
    args = ap.parse_args()

    extra = {"meta.json": ""}
    try:
        module = torch.jit.load(args.file, _extra_files=extra)
    except Exception as e:  # noqa: BLE001 - any load failure is the file's
        fail(1, "cannot load '%s': %s" % (args.file, str(e).splitlines()[0][:200]))
    module.eval()
    try:
        meta = json.loads(extra["meta.json"])
    except ValueError:
        fail(2, "'%s' has no meta.json: not a cotrain export" % args.file)
    agent, dim = meta.get("agent", ""), int(meta.get("observation_dim", 0))
    if args.expect_agent and agent != args.expect_agent:
        fail(2, "'%s' is the %s's policy, not the %s's" % (args.file, agent, args.expect_agent))
    print("load_policy.py: %s policy, observation_dim %d, trained %d env steps"
          % (agent, dim, meta.get("training_steps", 0)), file=sys.stderr)

    with torch.no_grad():
        for n, line in enumerate(sys.stdin, 1):
            line = line.strip()
            if not line:
                continue
            try:
                obs = [float(v) for v in line.split(",")]
            except ValueError:
                obs = []
            if len(obs) != dim:
                fail(2, "line %d: expected %d comma-separated numbers (the %s's observation)"
                     % (n, dim, agent))
            x = torch.tensor([obs], dtype=torch.float32)
            print("%.9g" % module(x).item())


if __name__ == "__main__":
    main()
