#!/usr/bin/python3
"""Checks the include rules of docs/architecture.md ("File map") and the homes of its "One home per
concept" that a name can pin down.

Every `#include "..."` of a project header in common/, proto/, learner/, actor/ and tools/ must be
one that its folder may include, the torch-free folders include no LibTorch header, and a name in
HOMES appears (outside comments) only in its home. Prints one line per violation (file:line, what,
the rule) and exits 1 when there is any. tests/ is not checked.

Usage:
  check_includes.py [ROOT]      check the tree at ROOT (default: this script's checkout)
  check_includes.py --self-test check that a tree breaking each rule is caught, and a clean one is not
"""

import os
import re
import sys
import tempfile

# Folder (most specific prefix wins) -> the project folders its files may include. A folder always
# may include itself.
ALLOWED = {
    "common/core": [],
    "common/util": [],
    "common/config": ["common/core", "common/util"],
    "common/env": ["common/core", "common/util", "common/config"],
    "common/rollout": ["common/core", "common/util", "common/config", "common/env"],
    "common/policy": ["common/core", "common/util", "common/config", "common/env"],
    "common/nn": ["common"],
    "common": ["common"],
    "proto/wire": ["common/core", "common/util", "common/config", "common/env", "common/rollout",
                   "cotrain"],
    "proto": ["common/core", "common/util", "common/config", "common/env", "common/rollout",
              "cotrain"],
    "actor": ["common", "proto", "cotrain"],
    "learner/server": ["common", "proto", "cotrain", "learner"],
    "learner": ["common", "proto", "cotrain"],
    "tools": ["common", "proto", "cotrain", "learner", "actor"],
}

# Files that must not include LibTorch (prefixes): the environment and everything the gRPC edge
# and the configs are built from, so that they build and test without it.
TORCH_FREE = ["common/core", "common/util", "common/config", "common/env", "common/rollout", "common/policy",
              "proto", "learner/server/service", "learner/server/validate",
              "learner/server/log_limiter", "learner/server/rollout_queue",
              "learner/server/session_hub", "learner/help_slot", "learner/collective"]

# Names only their home may mention: (pattern, the home's path prefix, the concept and its header).
HOMES = [
    (re.compile(r"\b(SslCredentials|SslCredentialsOptions|SslServerCredentials|"
                r"SslServerCredentialsOptions|InsecureChannelCredentials|InsecureServerCredentials|"
                r"SetSslTargetNameOverride|kBearerPrefix)\b"),
     "proto/wire/", "transport security (gRPC credentials, the bearer token) lives in "
     "proto/wire/security.h"),
    (re.compile(r"\bMetricsServer::Start\b"), "common/util/metrics_exporter",
     "a process starts --metrics-addr through ServeProcessMetrics "
     "(common/util/metrics_exporter.h)"),
    (re.compile(r"\bGRPC_ARG_(?:KEEPALIVE_TIME_MS|KEEPALIVE_TIMEOUT_MS|"
                r"HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS)\s*,\s*\d+"),
     "proto/wire/protocol.h", "the keepalive numbers both ends agree on live in "
     "proto/wire/protocol.h"),
]

SOURCE_DIRS = ["common", "proto", "learner", "actor", "tools"]
INCLUDE = re.compile(r'^\s*#\s*include\s+([<"])([^>"]+)[>"]')
TORCH_HEADER = re.compile(r"^(torch|ATen|c10)/")


def rule_for(path, table):
    best = None
    for prefix in table:
        if path == prefix or path.startswith(prefix + "/"):
            if best is None or len(prefix) > len(best):
                best = prefix
    return best


def allowed(folder, header):
    if header.startswith(folder + "/"):
        return True
    return any(header == a or header.startswith(a + "/") for a in ALLOWED[folder])


def check(root):
    problems = []
    for top in SOURCE_DIRS:
        for dirpath, _, files in os.walk(os.path.join(root, top)):
            for name in sorted(files):
                if not name.endswith((".h", ".cc")):
                    continue
                full = os.path.join(dirpath, name)
                rel = os.path.relpath(full, root).replace(os.sep, "/")
                folder = rule_for(rel, ALLOWED)
                torch_free = any(rel.startswith(p) for p in TORCH_FREE)
                with open(full, encoding="utf-8", errors="replace") as f:
                    for lineno, line in enumerate(f, 1):
                        code = line.split("//", 1)[0]
                        for pattern, home, rule in HOMES:
                            hit = pattern.search(code)
                            if hit and not rel.startswith(home):
                                problems.append(f"{rel}:{lineno}: {hit.group(0)}: {rule} "
                                                f"(docs/architecture.md)")
                        m = INCLUDE.match(line)
                        if not m:
                            continue
                        quote, header = m.groups()
                        if quote == "<":
                            if torch_free and TORCH_HEADER.match(header):
                                problems.append(f"{rel}:{lineno}: #include <{header}>: "
                                                f"{rel} is torch-free (docs/architecture.md)")
                            continue
                        if "/" not in header:
                            continue  # a header beside the file
                        top_dir = header.split("/")[0]
                        if top_dir not in SOURCE_DIRS + ["cotrain"]:
                            continue  # a third-party header in quotes
                        if not allowed(folder, header):
                            problems.append(
                                f'{rel}:{lineno}: #include "{header}": {folder}/ may include only '
                                f"{', '.join(sorted(ALLOWED[folder]))} (docs/architecture.md)")
    return problems


def self_test():
    cases = {
        "common/env/a.h": '#include "learner/ppo.h"\n',            # common -> learner
        "common/util/b.h": '#include "common/env/vector_env.h"\n',  # util -> env
        "common/core/g.h": '#include "common/util/status.h"\n',    # core -> anything
        "actor/c.cc": '#include "learner/co_trainer.h"\n',          # actor -> learner
        "learner/d.cc": '#include "actor/sampler.h"\n',             # learner -> actor
        "proto/wire/e.cc": '#include "common/nn/models.h"\n',       # wire -> nn
        "common/env/f.cc": "#include <torch/torch.h>\n",            # torch in a torch-free file
        "learner/server/validate.cc": "#include <ATen/ATen.h>\n",
        "learner/server/h.cc": "auto c = grpc::InsecureServerCredentials();\n",  # not its home
        "actor/client/i.cc": 'std::string v = wire::kBearerPrefix + token;\n',
        "learner/server/j.cc": "auto m = MetricsServer::Start(addr, {registry});\n",
        "actor/client/k.cc": "args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 5000);\n",
    }
    clean = {
        "common/nn/ok.cc": '#include "common/env/vector_env.h"\n#include <torch/torch.h>\n',
        "learner/server/learner_run.cc": '#include "learner/co_trainer.h"\n',
        "tools/ok.cc": '#include "actor/sampler.h"\n#include "learner/ppo.h"\n',
        "actor/ok.cc": '#include "proto/wire/convert.h"\n#include "cotrain/v1/learner.pb.h"\n',
        "proto/wire/ok.cc": "auto c = grpc::SslServerCredentials(o);\n",  # in its home
        "actor/client/ok.cc": "// grpc::SslCredentials is made by wire::ChannelCredentials\n",
        "actor/client/ok2.cc": "args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, wire::kActorPingMs);\n",
        "common/util/metrics_exporter.cc": "auto s = MetricsServer::Start(addr, {r});\n",
    }
    failures = 0
    with tempfile.TemporaryDirectory() as root:
        for rel, text in clean.items():
            os.makedirs(os.path.dirname(os.path.join(root, rel)), exist_ok=True)
            with open(os.path.join(root, rel), "w") as f:
                f.write(text)
        found = check(root)
        if found:
            print("self-test: a clean tree was flagged:", *found, sep="\n  ")
            failures += 1
        for rel, text in cases.items():
            path = os.path.join(root, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w") as f:
                f.write(text)
            found = [p for p in check(root) if p.startswith(rel + ":")]
            if len(found) != 1:
                print(f"self-test: {rel} ({text.strip()}) gave {len(found)} problems, expected 1")
                failures += 1
            os.remove(path)
    print(f"check_includes self-test: {len(cases)} violations, {len(clean)} clean files, "
          f"{failures} failures")
    return 1 if failures else 0


def main():
    if sys.argv[1:2] in (["-h"], ["--help"]):
        print(__doc__.strip())
        return 0
    if sys.argv[1:] == ["--self-test"]:
        return self_test()
    root = sys.argv[1] if len(sys.argv) > 1 else os.path.dirname(os.path.dirname(
        os.path.abspath(__file__)))
    problems = check(root)
    for p in problems:
        print(p)
    print(f"check_includes: {len(problems)} violations of the include rules")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
