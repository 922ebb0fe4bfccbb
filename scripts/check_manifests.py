#!/usr/bin/python3
"""Static checks of cotrain's deployment files (no Docker engine, no cluster needed).

    scripts/check_manifests.py [--root DIR] [--no-self-test] [-v] [--sweep-job FILE]

Checks, from the repository root (or --root):
  docker/Dockerfile   multi-stage, every stage FROM Debian 12; the build stage runs scripts/deps.sh
                      (so it installs exactly its COTRAIN_PACKAGES) and scripts/build.sh with no extra
                      CMake options (so the binaries match ./scripts/test.sh); the runtime stage
                      installs only runtime libraries, covering every library of the build set;
                      non-root USER; COPYs cotrain-learner, cotrain-actor, cotrain, configs/ and the
                      entrypoints; .dockerignore keeps build trees and .git out of the context.
  docker/compose.yaml learner + scalable actor services on the image; flags, volumes, configs and
                      secrets consistent; non-root; resources; no fixed actor seed.
  docker/k8s/**       every file parses (multi-document); the kustomization lists every manifest;
                      learner: one replica, --listen port == containerPort == Service targetPort,
                      grpc readiness/liveness probes on --health-addr's port when TLS is on (else
                      --listen's), run dir on a PersistentVolumeClaim, config
                      from the ConfigMap via --config (its keys known to configs/default.yaml), TLS
                      and token from Secrets by path flags; actors: a Deployment with replicas,
                      --learner naming the learner Service and its port, per-pod seeds; every pod
                      non-root with requests and limits; no secret material in git.
  --sweep-job FILE    instead of the above: FILE, a Job written by scripts/sweep.sh --k8s-job
                      (Indexed, configs x seeds completions, its pod script run per index with
                      a stub cotrain; five mutated copies must fail)
  docker/*.sh         shell syntax; the learner entrypoint adds --resume exactly when a complete
                      checkpoint exists; the actor entrypoint gives replicas different seeds.
Then (unless --no-self-test) it runs the same checks on mutated copies in a temp dir and requires
each of them to fail, so that the checks themselves are known to bite.
Exit status 0 when everything holds, 1 otherwise; every failure is one line naming file and cause.
"""
import os
import re
import shutil
import stat
import subprocess
import sys

import cli_common  # noqa: E402  (scripts/: one-line errors, exit 2)
import tempfile

try:
    import yaml
except ImportError:  # Debian's python3-yaml
    sys.exit("check_manifests: python3-yaml is missing (apt-get install python3-yaml)")

DEBIAN12 = re.compile(r"^debian:(12|bookworm)(\.\d+)?(-slim)?(@sha256:[0-9a-f]{64})?$")
BINARIES = ("cotrain-learner", "cotrain-actor", "cotrain")

# Runtime package of each library package of the build set (scripts/deps.sh). A library package
# added to deps.sh must be added here and to the Dockerfile's runtime stage, or the check fails.
DEV_TO_RUNTIME = {
    "libtorch-dev": ["libtorch1.13"],
    "libopenblas0-pthread": ["libopenblas0-pthread"],
    "libgloo-dev": ["libgloo0"],
    "libgrpc++-dev": ["libgrpc++1.51", "libgrpc29", "libabsl20220623", "libre2-9", "libc-ares2",
                      "libssl3", "zlib1g"],
    "libprotobuf-dev": ["libprotobuf32"],
    "libspdlog-dev": ["libspdlog1.10", "libfmt9"],
    "libyaml-cpp-dev": ["libyaml-cpp0.7"],
    "prometheus-cpp-dev": ["libprometheus-cpp-core1.0", "libprometheus-cpp-pull1.0"],
}
# Build-set packages with nothing to carry into the runtime image.
BUILD_ONLY = {
    "cmake", "g++", "gcc", "make", "pkg-config", "protobuf-compiler", "protobuf-compiler-grpc",
    "libeigen3-dev", "libcli11-dev", "nlohmann-json3-dev",  # header-only
    "libgtest-dev", "libgmock-dev",                          # tests
    "openssl",                                               # CLI for scripts/make_certs.sh
    "iproute2",                                              # ip netns for scripts/cluster_test.sh
    "clang-format",                                          # the format check of test.sh
    "prometheus",                                            # the real scrape test (tests/metrics)
    "podman", "buildah", "runc", "debootstrap",              # scripts/container_test.sh
}
# Compilers and their static runtimes (clang and libFuzzer for the fuzz targets) are build-only too.
BUILD_ONLY_PATTERN = re.compile(r"^(clang(-\d+)?|llvm(-\d+)?(-dev)?|libclang-rt-\d+-dev|lld(-\d+)?)$")
RUNTIME_ALLOWED = {p for v in DEV_TO_RUNTIME.values() for p in v} | {
    "ca-certificates", "libgomp1", "libstdc++6", "libgcc-s1", "tini", "dumb-init"}


class Checks:
    def __init__(self, root, verbose=False):
        self.root = root
        self.verbose = verbose
        self.failures = []
        self.passed = 0

    def ok(self, cond, where, msg):
        if cond:
            self.passed += 1
        else:
            self.failures.append(f"{where}: {msg}")
        return bool(cond)

    def path(self, rel):
        return os.path.join(self.root, rel)

    def read(self, rel):
        p = self.path(rel)
        if not self.ok(os.path.isfile(p), rel, "missing"):
            return None
        with open(p, encoding="utf-8") as f:
            return f.read()

    # ------------------------------------------------------------------ scripts/deps.sh
    def deps_packages(self):
        text = self.read("scripts/deps.sh")
        if text is None:
            return []
        m = re.search(r"^\s*COTRAIN_PACKAGES=\((.*?)\)", text, re.S | re.M)
        if not self.ok(m, "scripts/deps.sh", "no COTRAIN_PACKAGES=( ... ) array"):
            return []
        pkgs = []
        for line in m.group(1).splitlines():
            pkgs += line.split("#", 1)[0].split()
        self.ok(pkgs, "scripts/deps.sh", "COTRAIN_PACKAGES is empty")
        return pkgs

    # ------------------------------------------------------------------ Dockerfile
    @staticmethod
    def dockerfile_instructions(text):
        out, cur = [], ""
        for raw in text.splitlines():
            line = raw.rstrip()
            if not cur and (not line.strip() or line.lstrip().startswith("#")):
                continue
            if cur and line.lstrip().startswith("#"):
                continue  # comment inside a continued instruction
            if line.endswith("\\"):
                cur += line[:-1] + " "
                continue
            cur += line
            parts = cur.strip().split(None, 1)
            out.append((parts[0].upper(), parts[1] if len(parts) > 1 else ""))
            cur = ""
        if cur.strip():
            parts = cur.strip().split(None, 1)
            out.append((parts[0].upper(), parts[1] if len(parts) > 1 else ""))
        return out

    @staticmethod
    def apt_installs(run_args):
        pkgs = []
        for cmd in re.split(r"&&|;|\|\|", run_args):
            words = cmd.split()
            if "apt-get" in words and "install" in words:
                for w in words[words.index("install") + 1:]:
                    if not w.startswith("-"):
                        pkgs.append(w)
        return pkgs

    def check_dockerfile(self, deps):
        rel = "docker/Dockerfile"
        text = self.read(rel)
        if text is None:
            return
        stages = []
        for ins, args in self.dockerfile_instructions(text):
            if ins == "FROM":
                words = args.split()
                words = [w for w in words if not w.startswith("--platform")]
                name = words[2] if len(words) >= 3 and words[1].lower() == "as" else None
                stages.append({"image": words[0], "name": name, "ins": []})
            elif stages:
                stages[-1]["ins"].append((ins, args))
        if not self.ok(len(stages) >= 2, rel, f"not multi-stage ({len(stages)} FROM lines)"):
            return
        for s in stages:
            self.ok(DEBIAN12.match(s["image"]), rel,
                    f"stage FROM {s['image']}: every stage must be FROM debian:12 (bookworm)")
        build, runtime = stages[0], stages[-1]
        self.ok(build["name"], rel, "the build stage has no name (FROM debian:12 AS build)")
        b_runs = [a for i, a in build["ins"] if i == "RUN"]
        b_copies = [a for i, a in build["ins"] if i in ("COPY", "ADD")]

        # Packages: deps.sh itself, or exactly its list.
        runs_deps = any(re.search(r"(^|[\s/])scripts/deps\.sh\b", a) for a in b_runs)
        if runs_deps:
            self.ok(any("scripts/deps.sh" in a or re.search(r"\s\.\s*$", a) for a in b_copies), rel,
                    "the build stage runs scripts/deps.sh but never COPYs it")
        else:
            installed = set(p for a in b_runs for p in self.apt_installs(a))
            missing, extra = set(deps) - installed, installed - set(deps)
            self.ok(not missing and not extra, rel,
                    "the build stage must run scripts/deps.sh or install exactly its COTRAIN_PACKAGES"
                    f" (missing: {sorted(missing)}, extra: {sorted(extra)})")
        # Build: scripts/build.sh with no extra CMake options, no cmake of its own.
        build_runs = [a for a in b_runs if re.search(r"scripts/build\.sh\b", a)]
        self.ok(build_runs, rel, "the build stage does not run scripts/build.sh (same CMake options "
                "as ./scripts/test.sh)")
        for a in build_runs:
            after = a.split("scripts/build.sh", 1)[1].split("&&", 1)[0]
            self.ok(not re.search(r"(^|\s)-D", after), rel,
                    f"scripts/build.sh is given extra CMake options ({after.strip()}): "
                    "./scripts/test.sh gives none")
        self.ok(not any(re.search(r"(^|[\s;&])cmake\s", a) for a in b_runs), rel,
                "the build stage calls cmake itself: use scripts/build.sh only")

        # Runtime stage: only runtime libraries, covering every library of the build set.
        r_runs = [a for i, a in runtime["ins"] if i == "RUN"]
        rt = [p for a in r_runs for p in self.apt_installs(a)]
        for p in rt:
            self.ok(not p.endswith("-dev") and p not in BUILD_ONLY and not BUILD_ONLY_PATTERN.match(p)
                    and not p.startswith("python3"),
                    rel, f"runtime stage installs {p}: only runtime libraries belong there")
            self.ok(p in RUNTIME_ALLOWED, rel,
                    f"runtime stage installs {p}, not a known runtime library (DEV_TO_RUNTIME)")
        self.ok(all("--no-install-recommends" in a for a in r_runs if self.apt_installs(a)), rel,
                "runtime apt-get install without --no-install-recommends")
        for p in deps:
            if p in BUILD_ONLY or BUILD_ONLY_PATTERN.match(p) or p.startswith("python3"):
                continue
            if not self.ok(p in DEV_TO_RUNTIME, rel,
                           f"build package {p} (scripts/deps.sh) has no runtime package: add it to "
                           "the runtime stage and to DEV_TO_RUNTIME in scripts/check_manifests.py"):
                continue
            for need in DEV_TO_RUNTIME[p]:
                self.ok(need in rt, rel, f"runtime stage lacks {need} (runtime library of {p})")
        # Non-root.
        users = [a.strip() for i, a in runtime["ins"] if i == "USER"]
        self.ok(users, rel, "runtime stage has no USER: the image must not run as root")
        if users:
            u = users[-1].split(":")[0]
            self.ok(u not in ("0", "root"), rel, f"runtime USER {users[-1]} is root")
        # What the image holds.
        r_copies = [a for i, a in runtime["ins"] if i == "COPY"]
        from_build = " ".join(a for a in r_copies if "--from=" in a)
        for b in BINARIES:
            self.ok(re.search(rf"(^|[\s/]){re.escape(b)}(\s|$)", from_build), rel,
                    f"runtime stage does not COPY --from the build stage {b}")
        self.ok(any(re.match(r"^configs/?\s", a) for a in r_copies), rel,
                "runtime stage does not COPY configs/")
        eps = [a for i, a in runtime["ins"] if i == "ENTRYPOINT"]
        self.ok(eps, rel, "runtime stage has no ENTRYPOINT")
        for script in ("learner-entrypoint.sh", "actor-entrypoint.sh"):
            self.ok(any(f"docker/{script}" in a for a in r_copies), rel,
                    f"runtime stage does not COPY docker/{script}")
        self.ok(os.path.isfile(self.path(".dockerignore")), ".dockerignore",
                "missing (the build context is the repository root)")
        ign = open(self.path(".dockerignore")).read().split() if os.path.isfile(
            self.path(".dockerignore")) else []
        for p in (".git", "build/", "build-*/", "docker/k8s/secrets/"):
            self.ok(p in ign or p.rstrip("/") in ign, ".dockerignore", f"does not exclude {p}")

    # ------------------------------------------------------------------ YAML helpers
    def load_yaml(self, rel):
        try:
            with open(self.path(rel), encoding="utf-8") as f:
                docs = [d for d in yaml.safe_load_all(f) if d is not None]
        except yaml.YAMLError as e:
            self.ok(False, rel, f"does not parse as YAML: {str(e).splitlines()[0]}")
            return []
        self.ok(docs, rel, "holds no YAML document")
        return docs

    @staticmethod
    def flags(argv):
        out, i = {}, 0
        argv = [str(a) for a in argv]
        while i < len(argv):
            a = argv[i]
            if a.startswith("--"):
                if "=" in a:
                    k, v = a.split("=", 1)
                    out[k] = v
                elif i + 1 < len(argv) and not argv[i + 1].startswith("--"):
                    out[a] = argv[i + 1]
                    i += 1
                else:
                    out[a] = True
            i += 1
        return out

    @staticmethod
    def hostport(addr):
        m = re.match(r"^(.+):(\d+)$", str(addr))
        return (m.group(1), int(m.group(2))) if m else (None, None)

    @staticmethod
    def key_paths(d, prefix=()):
        if isinstance(d, dict):
            for k, v in d.items():
                yield prefix + (k,)
                yield from Checks.key_paths(v, prefix + (k,))

    def check_config_keys(self, where, text, same_as_default=False):
        try:
            cfg = yaml.safe_load(text)
        except yaml.YAMLError as e:
            self.ok(False, where, f"the config does not parse: {str(e).splitlines()[0]}")
            return
        if cfg is None:
            return
        if not self.ok(isinstance(cfg, dict), where, "the config is not a YAML mapping"):
            return
        ref_text = self.read("configs/default.yaml")
        if ref_text is None:
            return
        ref = yaml.safe_load(ref_text) or {}
        known = set(self.key_paths(ref))
        for kp in self.key_paths(cfg):
            self.ok(kp in known, where,
                    f"unknown key {'.'.join(map(str, kp))} (not in configs/default.yaml)")
        if not same_as_default:
            return
        # The cluster trains what a local run trains: the same config, not only known keys.
        diff = [kp for kp in sorted(set(self.key_paths(ref)) | set(self.key_paths(cfg)), key=str)
                if self.get_path(ref, kp) != self.get_path(cfg, kp)]
        self.ok(not diff, where, "differs from configs/default.yaml at %s (regenerate it: "
                "scripts/check_manifests.py --write-configmap)" % ", ".join(
                    "%s: %r vs %r" % (".".join(map(str, kp)), self.get_path(cfg, kp),
                                      self.get_path(ref, kp)) for kp in diff[:3]))

    @staticmethod
    def get_path(d, kp):
        for k in kp:
            if not isinstance(d, dict) or k not in d:
                return "<missing>"
            d = d[k]
        return d

    def check_container_hardening(self, where, pod_spec, ctr):
        """Non-root (pod or container securityContext), no privilege escalation, CPU and memory
        requests and limits."""
        psc, csc = pod_spec.get("securityContext") or {}, ctr.get("securityContext") or {}
        nonroot = (csc.get("runAsNonRoot", psc.get("runAsNonRoot")) is True and
                   csc.get("runAsUser", psc.get("runAsUser", 1)) != 0)
        self.ok(nonroot, where, "not non-root (securityContext runAsNonRoot: true, runAsUser != 0)")
        self.ok(csc.get("allowPrivilegeEscalation") is False, where,
                "securityContext.allowPrivilegeEscalation must be false")
        r = ctr.get("resources") or {}
        for kind in ("requests", "limits"):
            self.ok(all(x in (r.get(kind) or {}) for x in ("cpu", "memory")), where,
                    f"resources.{kind} needs cpu and memory")

    # ------------------------------------------------------------------ compose
    def check_compose(self):
        rel = "docker/compose.yaml"
        if not os.path.isfile(self.path(rel)):
            self.ok(False, rel, "missing")
            return
        docs = self.load_yaml(rel)
        if not docs:
            return
        c = docs[0]
        svcs = c.get("services") or {}
        lr, ac = svcs.get("learner"), svcs.get("actor")
        if not (self.ok(isinstance(lr, dict), rel, "no service 'learner'")
                and self.ok(isinstance(ac, dict), rel, "no service 'actor'")):
            return
        for name, s in (("learner", lr), ("actor", ac)):
            img = str(s.get("image", ""))
            self.ok(re.match(r"^(\$\{COTRAIN_IMAGE:-)?([\w.\-/:]*/)?cotrain(:[\w.\-]+)?\}?$", img), rel,
                    f"service {name}: image '{img}' is not the cotrain image")
            user = str(s.get("user", ""))
            self.ok(user and user.split(":")[0] not in ("0", "root"), rel,
                    f"service {name}: user must be set and non-root (got '{user}')")
            res = ((s.get("deploy") or {}).get("resources") or {})
            for k in ("limits", "reservations"):
                r = res.get(k) or {}
                self.ok("cpus" in r and "memory" in r, rel,
                        f"service {name}: deploy.resources.{k} needs cpus and memory")
        self.ok(lr.get("image") == ac.get("image"), rel, "learner and actor use different images")
        b = lr.get("build") or {}
        ctx = os.path.normpath(os.path.join(self.root, "docker", str(b.get("context", "."))))
        self.ok(ctx == os.path.normpath(self.root), rel, "learner build context is not the repo root")
        self.ok(os.path.normpath(os.path.join(ctx, str(b.get("dockerfile", "Dockerfile"))))
                == os.path.normpath(self.path("docker/Dockerfile")), rel,
                "learner build.dockerfile is not docker/Dockerfile")
        lf = self.flags((lr.get("entrypoint") or [])[1:] + list(lr.get("command") or []))
        af = self.flags((ac.get("entrypoint") or [])[1:] + list(ac.get("command") or []))
        self.ok("learner-entrypoint.sh" in " ".join(lr.get("entrypoint") or []), rel,
                "learner entrypoint is not learner-entrypoint.sh (decides --resume)")
        self.ok("actor-entrypoint.sh" in " ".join(ac.get("entrypoint") or []), rel,
                "actor entrypoint is not actor-entrypoint.sh (derives per-replica seeds)")
        for f in ("--config", "--listen", "--run-dir"):
            self.ok(f in lf, rel, f"learner command lacks {f}")
        _, lport = self.hostport(lf.get("--listen", ""))
        aenv = ac.get("environment") or {}
        if isinstance(aenv, list):
            aenv = dict(str(x).split("=", 1) for x in aenv if "=" in str(x))
        host, aport = self.hostport(af.get("--learner", str(aenv.get("COTRAIN_LEARNER", ""))))
        lenv = lr.get("environment") or {}
        self.ok(str(aenv.get("COTRAIN_LEARNER_RANKS", "1")) == str(lenv.get("COTRAIN_WORLD_SIZE", "1")),
                rel, f"actor COTRAIN_LEARNER_RANKS ({aenv.get('COTRAIN_LEARNER_RANKS', '1')}) differs "
                f"from the learner's COTRAIN_WORLD_SIZE ({lenv.get('COTRAIN_WORLD_SIZE', '1')})")
        self.ok(str(lr.get("hostname", "")).endswith("-0"), rel,
                "learner hostname must end in -0: learner-entrypoint.sh takes the rank from it")
        for name, s in svcs.items():
            if name in ("learner", "actor") or "learner-entrypoint.sh" not in " ".join(s.get("entrypoint") or []):
                continue
            m = re.match(r".*-(\d+)$", str(s.get("hostname", "")))
            self.ok(m and m.group(1) != "0", rel, f"learner rank service {name}: hostname must end in "
                    "-R (R >= 1), the rank")
            sf = self.flags(list(s.get("command") or []))
            self.ok(sf == lf, rel, f"learner rank service {name}: command differs from the learner's")
            self.ok(not s.get("ports"), rel, f"learner rank service {name} publishes ports (only rank 0 "
                    "is for actors on other hosts)")
        aliases = {"learner"} | set(((lr.get("networks") or {}).get("default") or {}).get("aliases")
                                    or [])
        self.ok(host in aliases, rel, f"actor --learner host '{host}' is not the learner service "
                f"or one of its aliases {sorted(aliases)}")
        self.ok(lport is not None and aport == lport, rel,
                f"actor --learner port {aport} != learner --listen port {lport}")
        self.ok("--seed" not in af, rel,
                "actor command fixes --seed: every `--scale` replica would sample the same episodes")
        self.ok("container_name" not in ac, rel, "actor has container_name: breaks --scale")
        self.ok(not ac.get("ports"), rel, "actor publishes ports: breaks --scale")
        vols = [str(v) for v in lr.get("volumes") or []]
        rd = lf.get("--run-dir")
        named = [v.split(":")[0] for v in vols if len(v.split(":")) >= 2 and v.split(":")[1] == rd]
        self.ok(named and named[0] in (c.get("volumes") or {}), rel,
                f"learner --run-dir {rd} is not a named volume (top-level volumes)")
        cfg = lf.get("--config")
        cfgs = [x for x in lr.get("configs") or [] if isinstance(x, dict) and x.get("target") == cfg]
        self.ok(cfgs or any(str(v).split(":")[1:2] == [cfg] for v in vols), rel,
                f"learner --config {cfg} is not mounted (configs: target)")
        for x in cfgs:
            src = (c.get("configs") or {}).get(x.get("source")) or {}
            p = os.path.normpath(os.path.join(self.root, "docker", str(src.get("file", ""))))
            if self.ok(os.path.isfile(p), rel, f"config {x.get('source')} file {src.get('file')} missing"):
                self.check_config_keys(rel + f" config {x.get('source')}", open(p).read())
        top_secrets = c.get("secrets") or {}
        for who, fl, need in (("learner", lf, ("--tls-cert", "--tls-key", "--token-file")),
                              ("actor", af, ("--tls-ca", "--token-file"))):
            s = lr if who == "learner" else ac
            listed = [x if isinstance(x, str) else x.get("source") for x in s.get("secrets") or []]
            for f in need:
                v = str(fl.get(f, ""))
                if not self.ok(v.startswith("/run/secrets/"), rel,
                               f"{who} {f} must name a compose secret (/run/secrets/NAME), got '{v}'"):
                    continue
                name = v[len("/run/secrets/"):]
                self.ok(name in listed and name in top_secrets, rel,
                        f"{who} {f} {v}: secret '{name}' not granted to the service or not declared")

    # ------------------------------------------------------------------ Kubernetes
    def check_k8s(self):
        kdir = "docker/k8s"
        if not self.ok(os.path.isdir(self.path(kdir)), kdir, "missing"):
            return
        files = []
        for dp, dn, fn in os.walk(self.path(kdir)):
            dn[:] = [d for d in dn if d != "secrets"]
            for f in sorted(fn):
                if f.endswith((".yaml", ".yml")):
                    files.append(os.path.relpath(os.path.join(dp, f), self.root))
        docs = []  # (file, doc)
        kust = None
        for rel in sorted(files):
            for d in self.load_yaml(rel):
                if not self.ok(isinstance(d, dict), rel, "a document is not a mapping"):
                    continue
                if d.get("kind") == "Kustomization":
                    kust = (rel, d)
                    continue
                md = d.get("metadata") or {}
                self.ok(d.get("apiVersion") and d.get("kind") and md.get("name"), rel,
                        "a document lacks apiVersion, kind or metadata.name")
                if d.get("kind") == "Secret":
                    self.ok(not d.get("data") and not d.get("stringData"), rel,
                            f"Secret {md.get('name')} carries secret material: never commit it "
                            "(secretGenerator from docker/k8s/secrets/ or kubectl create secret)")
                docs.append((rel, d))
        if not self.ok(kust, kdir, "no kustomization.yaml"):
            return
        krel, k = kust
        res = k.get("resources") or []
        for r in res:
            self.ok(os.path.isfile(os.path.join(self.path(kdir), r)), krel, f"resource {r} missing")
        for rel in files:
            sub = os.path.relpath(rel, kdir)
            if os.path.dirname(sub) == "" and sub != os.path.basename(krel):
                self.ok(sub in res, krel, f"{sub} is not listed in resources")
        secrets = {}  # name -> set of keys
        for g in k.get("secretGenerator") or []:
            keys = set()
            for f in g.get("files") or []:
                key, _, src = str(f).partition("=")
                keys.add(key if src else os.path.basename(key))
                src = src or key
                self.ok(os.path.dirname(src).split("/")[0] == "secrets", krel,
                        f"secretGenerator {g.get('name')} reads {src} outside docker/k8s/secrets/ "
                        "(the only directory kept out of git)")
            for lit in g.get("literals") or []:
                self.ok(False, krel, f"secretGenerator {g.get('name')} has literal secret material")
            secrets[g.get("name")] = keys
        for rel, d in docs:
            if d.get("kind") == "Secret":
                secrets[d["metadata"]["name"]] = set()
        configmaps = {d["metadata"]["name"]: (rel, d) for rel, d in docs if d.get("kind") == "ConfigMap"}
        pvcs = {d["metadata"]["name"] for rel, d in docs if d.get("kind") == "PersistentVolumeClaim"}
        services = [(rel, d) for rel, d in docs if d.get("kind") == "Service"]
        image_names = {str(i.get("name")) for i in k.get("images") or []} | {"cotrain"}

        def pod_spec(d):
            if d.get("kind") == "Pod":
                return d.get("spec") or {}
            return ((d.get("spec") or {}).get("template") or {}).get("spec") or {}

        def pod_labels(d):
            if d.get("kind") == "Pod":
                return (d.get("metadata") or {}).get("labels") or {}
            return (((d.get("spec") or {}).get("template") or {}).get("metadata") or {}).get("labels") or {}

        workloads = [(rel, d) for rel, d in docs if d.get("kind") in ("Deployment", "StatefulSet", "Pod",
                                                                      "Job", "DaemonSet")]
        learner = actor = None
        for rel, d in workloads:
            name = d["metadata"].get("name")
            spec = pod_spec(d)
            for ctr in spec.get("containers") or []:
                where = f"{rel} {d['kind']}/{name} container {ctr.get('name')}"
                img = str(ctr.get("image", ""))
                self.ok(img.split("@")[0].rsplit(":", 1)[0] in image_names or
                        img.split("@")[0].rsplit(":", 1)[0].endswith("/cotrain"), where,
                        f"image '{img}' is not the cotrain image")
                self.check_container_hardening(where, spec, ctr)
                argv = [str(x) for x in (ctr.get("command") or []) + (ctr.get("args") or [])]
                joined = " ".join(argv)
                for script in ("learner-entrypoint.sh", "actor-entrypoint.sh"):
                    if script in joined:
                        self.ok(os.path.isfile(self.path(f"docker/{script}")), where,
                                f"uses {script}, which is not in docker/")
                if "learner-entrypoint.sh" in joined or "cotrain-learner" in argv[:1]:
                    learner = (rel, d, ctr, spec)
                elif "actor-entrypoint.sh" in joined or "cotrain-actor" in argv[:1]:
                    actor = (rel, d, ctr, spec)

        def mount_volume(spec, ctr, path, where, what):
            """The volume (dict) mounted at the directory holding `path` (or at `path`)."""
            for m in ctr.get("volumeMounts") or []:
                mp = str(m.get("mountPath", "")).rstrip("/")
                if mp and (path == mp or os.path.dirname(path) == mp or
                           (m.get("subPath") and path == mp)):
                    for v in spec.get("volumes") or []:
                        if v.get("name") == m.get("name"):
                            return v, m
                    return {"name": m.get("name")}, m
            self.ok(False, where, f"{what} {path} is on no volumeMount")
            return None, None

        def scraped(d, ctr, flags, where):
            """--metrics-addr: a containerPort, and the pod annotated for Prometheus at that port."""
            if not self.ok("--metrics-addr" in flags, where, "no --metrics-addr (Prometheus metrics; "
                           "docs/cluster.md, \"Metrics\")"):
                return
            _, mport = self.hostport(flags.get("--metrics-addr", ""))
            cports = [p.get("containerPort") for p in ctr.get("ports") or []]
            self.ok(mport is not None and mport in cports, where,
                    f"--metrics-addr port {mport} is not a containerPort {cports}")
            ann = ((((d.get("spec") or {}).get("template") or {}).get("metadata") or {})
                   .get("annotations") or {})
            self.ok(str(ann.get("prometheus.io/scrape")) == "true", where,
                    "pod template lacks the annotation prometheus.io/scrape: \"true\"")
            self.ok(str(ann.get("prometheus.io/port")) == str(mport), where,
                    f"annotation prometheus.io/port ({ann.get('prometheus.io/port')}) != "
                    f"--metrics-addr port {mport}")

        def secret_file(spec, ctr, flags, flag, where):
            path = flags.get(flag)
            if not self.ok(isinstance(path, str), where, f"no {flag} (mount the file from a Secret)"):
                return
            v, m = mount_volume(spec, ctr, path, where, flag)
            if v is None:
                return
            sname = (v.get("secret") or {}).get("secretName")
            if not self.ok(sname, where, f"{flag} {path} is not mounted from a Secret"):
                return
            if self.ok(sname in secrets, where, f"{flag}: Secret {sname} is not defined "
                       "(kustomization secretGenerator)"):
                key = os.path.basename(path)
                keys = secrets[sname]
                self.ok(not keys or key in keys, where,
                        f"{flag} {path}: Secret {sname} has no key {key} (has {sorted(keys)})")

        # --- learner
        if self.ok(learner, kdir, "no learner workload (a container running learner-entrypoint.sh)"):
            rel, d, ctr, spec = learner
            where = f"{rel} {d['kind']}/{d['metadata']['name']}"
            self.ok(d["kind"] in ("StatefulSet", "Deployment"), where, "learner must be a StatefulSet or Deployment")
            reps = (d.get("spec") or {}).get("replicas")
            lenv = {e.get("name"): e for e in ctr.get("env") or []}
            world = str((lenv.get("COTRAIN_WORLD_SIZE") or {}).get("value", "1"))
            self.ok(isinstance(reps, int) and reps >= 1 and world == str(reps), where,
                    f"learner replicas ({reps}) must equal env COTRAIN_WORLD_SIZE ({world}): one "
                    "replica per learner rank")
            if d["kind"] == "Deployment":
                self.ok(reps == 1, where, "a learner Deployment needs replicas: 1 (ranks need a "
                        "StatefulSet: the rank is the pod ordinal)")
            if d["kind"] == "StatefulSet":
                self.ok(d["spec"].get("podManagementPolicy") == "Parallel", where,
                        "learner StatefulSet needs podManagementPolicy: Parallel (with OrderedReady "
                        "rank 1 would wait for rank 0 to be Ready, which waits for rank 1)")
                self.ok(((lenv.get("POD_NAME") or {}).get("valueFrom") or {}).get("fieldRef", {})
                        .get("fieldPath") == "metadata.name", where,
                        "learner env POD_NAME must come from the downward API (metadata.name): the "
                        "rank is its ordinal")
                gov = d["spec"].get("serviceName")
                heads = [s for _, s in services if s["metadata"]["name"] == gov]
                if self.ok(heads, where, f"serviceName {gov} is not a Service here"):
                    hs = heads[0].get("spec") or {}
                    self.ok(hs.get("clusterIP") == "None", where, f"Service {gov} must be headless")
                    self.ok(hs.get("publishNotReadyAddresses") is True, where,
                            f"headless Service {gov} needs publishNotReadyAddresses: true (ranks "
                            "meet before they are Ready)")
                    rank0 = f"{d['metadata']['name']}-0.{gov}"
                    rdv = (lenv.get("COTRAIN_RENDEZVOUS") or {}).get("value", f"{rank0}:29400")
                    rhost, rport = self.hostport(rdv)
                    self.ok(rhost == rank0 or str(rhost).startswith(rank0 + "."), where,
                            f"rendezvous {rdv} is not rank 0's stable name {rank0}")
                    self.ok(rport in [p.get("port") for p in hs.get("ports") or []], where,
                            f"rendezvous port {rport} is not a port of Service {gov}")
                    self.ok(rport in [p.get("containerPort") for p in ctr.get("ports") or []], where,
                            f"rendezvous port {rport} is not a containerPort")
            if d["kind"] == "Deployment":
                self.ok(((d["spec"].get("strategy") or {}).get("type")) == "Recreate", where,
                        "a learner Deployment needs strategy Recreate (never two learners on one run dir)")
            fl = self.flags(ctr.get("args") or [])
            for f in ("--config", "--listen", "--run-dir"):
                self.ok(f in fl, where, f"learner args lack {f}")
            _, port = self.hostport(fl.get("--listen", ""))
            cports = [p.get("containerPort") for p in ctr.get("ports") or []]
            pname = {p.get("name"): p.get("containerPort") for p in ctr.get("ports") or []}
            self.ok(port is not None and port in cports, where,
                    f"--listen port {port} is not a containerPort {cports}")
            # Probes: the kubelet's grpc probe speaks neither TLS nor tokens, so with --tls-cert
            # they must target the plaintext health-only port (--health-addr), else --listen.
            probe_port = port
            if "--tls-cert" in fl:
                if self.ok("--health-addr" in fl, where,
                           "learner with --tls-cert needs --health-addr (kubelet probes are plaintext)"):
                    _, probe_port = self.hostport(fl.get("--health-addr", ""))
                    self.ok(probe_port is not None and probe_port in cports, where,
                            f"--health-addr port {probe_port} is not a containerPort {cports}")
                    self.ok(probe_port != port, where, "--health-addr must differ from --listen")
            for probe in ("readinessProbe", "livenessProbe"):
                pr = ctr.get(probe)
                if self.ok(isinstance(pr, dict) and "grpc" in pr, where,
                           f"no {probe} with grpc: (the learner serves grpc.health.v1)"):
                    self.ok(pr["grpc"].get("port") == probe_port, where,
                            f"{probe} grpc port {pr['grpc'].get('port')} != health port {probe_port}")
            sp = ctr.get("startupProbe")
            if isinstance(sp, dict) and "grpc" in sp:
                self.ok(sp["grpc"].get("port") == probe_port, where,
                        f"startupProbe grpc port {sp['grpc'].get('port')} != health port {probe_port}")
            # run dir on a PVC
            rd = fl.get("--run-dir")
            vct = {t["metadata"]["name"] for t in (d.get("spec") or {}).get("volumeClaimTemplates") or []
                   if isinstance(t, dict) and t.get("metadata")}
            on_pvc = False
            for m in ctr.get("volumeMounts") or []:
                if str(m.get("mountPath", "")).rstrip("/") == str(rd).rstrip("/"):
                    vol = next((v for v in spec.get("volumes") or [] if v.get("name") == m.get("name")), None)
                    if vol is None:
                        on_pvc = m.get("name") in vct
                    else:
                        claim = (vol.get("persistentVolumeClaim") or {}).get("claimName")
                        on_pvc = claim in pvcs
            self.ok(on_pvc, where, f"learner --run-dir {rd} is not mounted from a PersistentVolumeClaim "
                    "(volumeClaimTemplates or a PersistentVolumeClaim in the kustomization)")
            # config from the ConfigMap
            cfg = fl.get("--config")
            if isinstance(cfg, str):
                v, m = mount_volume(spec, ctr, cfg, where, "--config")
                if v is not None:
                    cm = (v.get("configMap") or {}).get("name")
                    if self.ok(cm in configmaps, where, f"--config {cfg} is not mounted from a defined "
                               f"ConfigMap (volume {v.get('name')}: {cm})"):
                        crel, cmd = configmaps[cm]
                        key = os.path.basename(cfg)
                        data = cmd.get("data") or {}
                        if self.ok(key in data, crel, f"ConfigMap {cm} has no key {key} (--config {cfg})"):
                            self.check_config_keys(f"{crel} ConfigMap {cm} {key}", data[key],
                                                   same_as_default=True)
            scraped(d, ctr, fl, where)
            for f in ("--tls-cert", "--tls-key", "--token-file"):
                secret_file(spec, ctr, fl, f, where)
            # Services in front of it
            labels = pod_labels(d)
            fronts = []
            for srel, s in services:
                sel = (s.get("spec") or {}).get("selector") or {}
                if sel and all(labels.get(a) == b for a, b in sel.items()):
                    targets = []
                    for p in (s.get("spec") or {}).get("ports") or []:
                        tp = p.get("targetPort", p.get("port"))
                        tp = pname.get(tp, tp) if isinstance(tp, str) else tp
                        targets.append(tp)
                        self.ok(tp in cports, srel, f"Service {s['metadata']['name']} targetPort {tp} "
                                f"is not a containerPort of the learner {cports}")
                        if tp == port:
                            fronts.append((s["metadata"]["name"], p.get("port"),
                                           (s.get("spec") or {}).get("clusterIP")))
                    self.ok(port in targets, srel, f"Service {s['metadata']['name']} has no port to the "
                            f"learner --listen port {port} (targets {targets})")
            self.ok(fronts, where, "no Service selects the learner pod")
            # --- actors
            if self.ok(actor, kdir, "no actor workload (a container running actor-entrypoint.sh)"):
                arel, ad, actr, aspec = actor
                awhere = f"{arel} {ad['kind']}/{ad['metadata']['name']}"
                self.ok(ad["kind"] == "Deployment", awhere, "actors must be a Deployment")
                reps = (ad.get("spec") or {}).get("replicas")
                self.ok(isinstance(reps, int) and reps >= 1, awhere,
                        f"actor Deployment needs replicas (the number of actors), got {reps}")
                af = self.flags(actr.get("args") or [])
                envs = {e.get("name"): e for e in actr.get("env") or []}
                learner_addr = af.get("--learner", (envs.get("COTRAIN_LEARNER") or {}).get("value", ""))
                self.ok("," not in str(learner_addr), awhere, "list the ranks with "
                        "COTRAIN_LEARNER_RANKS, not by hand in --learner / COTRAIN_LEARNER")
                ranks = str((envs.get("COTRAIN_LEARNER_RANKS") or {}).get("value", "1"))
                lreps = (d.get("spec") or {}).get("replicas")
                self.ok(ranks == str(lreps), awhere, f"actor env COTRAIN_LEARNER_RANKS ({ranks}) must "
                        f"equal the learner's replicas ({lreps}): actors must know every rank")
                host, aport = self.hostport(learner_addr)
                short = (host or "").split(".")[0]
                match = [f for f in fronts if f[0] == short and f[2] != "None"]
                self.ok(match, awhere, f"actor --learner host '{host}' is not a (ClusterIP) Service "
                        f"selecting the learner ({[f[0] for f in fronts]})")
                if match:
                    self.ok(aport == match[0][1], awhere, f"actor --learner port {aport} != Service "
                            f"{match[0][0]} port {match[0][1]}")
                self.ok("--seed" not in af, awhere, "actor args fix --seed: every replica would "
                        "sample the same episodes (the entrypoint derives it from POD_NAME)")
                self.ok(((envs.get("POD_NAME") or {}).get("valueFrom") or {}).get("fieldRef", {})
                        .get("fieldPath") == "metadata.name", awhere,
                        "actor env POD_NAME must come from the downward API (metadata.name): seeds")
                scraped(ad, actr, af, awhere)
                for f in ("--tls-ca", "--token-file"):
                    secret_file(aspec, actr, af, f, awhere)

    # ------------------------------------------------------------------ entrypoints
    def check_entrypoints(self):
        for s in ("learner-entrypoint.sh", "actor-entrypoint.sh"):
            rel = f"docker/{s}"
            p = self.path(rel)
            if not self.ok(os.path.isfile(p), rel, "missing"):
                return
            self.ok(os.stat(p).st_mode & stat.S_IXUSR, rel, "not executable")
            r = subprocess.run(["/bin/sh", "-n", p], capture_output=True, text=True)
            if not self.ok(r.returncode == 0, rel, f"shell syntax error: {r.stderr.strip()}"):
                return
        with tempfile.TemporaryDirectory() as t:
            bindir = os.path.join(t, "bin")
            os.mkdir(bindir)
            for b in ("cotrain-learner", "cotrain-actor"):
                with open(os.path.join(bindir, b), "w") as f:
                    # FAKE_MARK=FILE: what the learner writes when the group stops at the budget.
                    f.write('#!/bin/sh\necho "ARGV $*"\n[ -z "${FAKE_MARK:-}" ] || echo x > "$FAKE_MARK"\n')
                os.chmod(os.path.join(bindir, b), 0o755)
            env = dict(os.environ, PATH=bindir + ":" + os.environ.get("PATH", "/usr/bin:/bin"))

            def run(script, args, extra=None):
                e = dict(env, **(extra or {}))
                r = subprocess.run([self.path(f"docker/{script}")] + args, capture_output=True,
                                   text=True, env=e, timeout=30)
                line = [x for x in r.stdout.splitlines() if x.startswith("ARGV ")]
                return r.returncode, (line[0][5:].split() if line else None), r.stderr

            rd = os.path.join(t, "run")
            ck = os.path.join(rd, "checkpoints", "ckpt-00000004")
            os.makedirs(ck)
            rel = "docker/learner-entrypoint.sh"
            rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", rd])
            self.ok(rc == 0 and argv is not None and "--resume" not in argv, rel,
                    f"with no checkpoint: expected no --resume, got rc={rc} argv={argv} {err.strip()}")
            for f in ("state.json", "config.yaml", "observer_model.pt", "observer_optim.pt",
                      "target_model.pt", "target_optim.pt"):
                with open(os.path.join(ck, f), "w") as fh:
                    fh.write("x\n")
            rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", rd])
            self.ok(rc == 0 and argv is not None and "--resume" not in argv, rel,
                    f"with a partial checkpoint (no COMPLETE): expected no --resume, got argv={argv}")
            with open(os.path.join(ck, "COMPLETE"), "w") as fh:
                fh.write("ckpt-00000004\n")
            rc, argv, err = run("learner-entrypoint.sh", [f"--run-dir={rd}", "--listen", "0.0.0.0:1"])
            self.ok(rc == 0 and argv is not None and argv.count("--resume") == 1, rel,
                    f"with a complete checkpoint: expected one --resume, got rc={rc} argv={argv} {err.strip()}")
            rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", rd, "--resume"])
            self.ok(argv is not None and argv.count("--resume") == 1, rel,
                    f"--resume given: expected it once, got argv={argv}")
            # Learner ranks: the rank from the pod name, the rendezvous at rank 0's stable name.
            rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", os.path.join(t, "r1")],
                                {"COTRAIN_WORLD_SIZE": "2", "POD_NAME": "cotrain-learner-1", "POD_IP": "10.1.2.3"})
            fl = self.flags(argv or [])
            self.ok(rc == 0 and fl.get("--world-size") == "2" and fl.get("--rank") == "1" and
                    fl.get("--rendezvous") == "cotrain-learner-0.cotrain-learner-headless:29400" and
                    fl.get("--group-host") == "10.1.2.3", rel,
                    f"COTRAIN_WORLD_SIZE=2 on pod cotrain-learner-1: expected --world-size 2 --rank 1, the "
                    f"rendezvous at rank 0 and --group-host POD_IP, got rc={rc} argv={argv} {err.strip()}")
            rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", os.path.join(t, "r1")],
                                {"COTRAIN_WORLD_SIZE": "2", "POD_NAME": "cotrain-learner-2"})
            self.ok(rc == 2 and argv is None and "replicas" in err, rel,
                    f"rank 2 of world size 2 must be refused naming the replicas, got rc={rc} {err.strip()}")
            rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", os.path.join(t, "r1")],
                                {"COTRAIN_WORLD_SIZE": "1", "POD_NAME": "cotrain-learner-0"})
            self.ok(rc == 0 and argv is not None and "--world-size" not in argv, rel,
                    f"one rank: expected no --world-size, got argv={argv}")
            # DONE: on every rank once its learner marks the budget (rank r > 0 keeps no other
            # file), then no restart trains or waits at the rendezvous again; never without it.
            for pod, extra in (("cotrain-learner-1", {"COTRAIN_WORLD_SIZE": "2"}),
                               ("cotrain-learner-0", {"COTRAIN_WORLD_SIZE": "2"}),
                               ("cotrain-learner-0", {})):
                d = os.path.join(t, "done-" + pod + "-" + str(len(extra)))
                os.makedirs(d)
                e = dict(extra, POD_NAME=pod)
                rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", d], e)
                self.ok(rc == 0 and argv is not None and not os.path.exists(os.path.join(d, "DONE")), rel,
                        f"{pod} {extra}: exit 0 without BUDGET_REACHED (interrupted) must not write DONE, "
                        f"got rc={rc} {err.strip()}")
                with open(os.path.join(d, "BUDGET_REACHED"), "w") as fh:
                    fh.write("stale\n")
                rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", d], e)
                self.ok(rc == 0 and not os.path.exists(os.path.join(d, "DONE")), rel,
                        f"{pod} {extra}: a BUDGET_REACHED left by an earlier start must not make DONE")
                rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", d],
                                    dict(e, FAKE_MARK=os.path.join(d, "BUDGET_REACHED")))
                self.ok(rc == 0 and os.path.exists(os.path.join(d, "DONE")), rel,
                        f"{pod} {extra}: the learner marked the budget and exited 0: expected DONE, "
                        f"got rc={rc} {err.strip()}")
                rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", d], e)
                self.ok(rc == 0 and argv is None and "DONE" in err, rel,
                        f"{pod} {extra}: with DONE a restart must exit 0 without starting the learner, "
                        f"got rc={rc} argv={argv} {err.strip()}")
                rc, argv, err = run("learner-entrypoint.sh", ["--run-dir", d], dict(e, COTRAIN_FORCE_START="1"))
                self.ok(rc == 0 and argv is not None, rel,
                        f"{pod} {extra}: COTRAIN_FORCE_START=1 must start the learner despite DONE")
            rel = "docker/actor-entrypoint.sh"
            rc, argv, err = run("actor-entrypoint.sh", ["--tls-ca", "/ca.crt"],
                                {"POD_NAME": "a", "COTRAIN_LEARNER_RANKS": "2"})
            fl = self.flags(argv or [])
            self.ok(fl.get("--learner") == "cotrain-learner-0.cotrain-learner-headless:50051,"
                    "cotrain-learner-1.cotrain-learner-headless:50051" and
                    fl.get("--tls-server-name") == "cotrain-learner", rel,
                    f"COTRAIN_LEARNER_RANKS=2: expected both ranks' addresses and --tls-server-name "
                    f"cotrain-learner, got rc={rc} argv={argv} {err.strip()}")
            seeds = []
            for pod in ("cotrain-actor-7d9f-abcde", "cotrain-actor-7d9f-fghij", "cotrain-actor-7d9f-abcde"):
                rc, argv, err = run("actor-entrypoint.sh", ["--envs", "8"], {"POD_NAME": pod})
                fl = self.flags(argv or [])
                self.ok(rc == 0 and "--learner" in fl and str(fl.get("--seed", "")).isdigit(), rel,
                        f"expected --learner and a numeric --seed, got rc={rc} argv={argv} {err.strip()}")
                seeds.append(fl.get("--seed"))
            self.ok(seeds[0] != seeds[1] and seeds[0] == seeds[2], rel,
                    f"seeds must differ between pods and repeat for one pod name, got {seeds}")
            rc, argv, err = run("actor-entrypoint.sh", ["--seed", "5", "--learner", "x:1"], {"POD_NAME": "p"})
            self.ok(argv is not None and argv.count("--seed") == 1 and "5" in argv, rel,
                    f"an explicit --seed must be kept as the only one, got argv={argv}")

    # ------------------------------------------------------------------ apt metadata (optional)
    def check_apt(self, deps):
        """Where apt metadata is present: the runtime names really are the libraries behind the -dev
        packages (catches a Debian soname bump). Skipped without apt-cache."""
        if not shutil.which("apt-cache"):
            return "skipped (no apt-cache)"
        try:
            osr = open("/etc/os-release").read()
        except OSError:
            osr = ""
        if not re.search(r'^VERSION_ID="?12"?$', osr, re.M):
            return "skipped (this host is not Debian 12, whose package names the image uses)"
        devs = [d for d in DEV_TO_RUNTIME if d in deps and d.endswith("-dev")]
        r = subprocess.run(["apt-cache", "show", "--no-all-versions"] + devs, capture_output=True,
                           text=True)
        depends = {}
        for stanza in r.stdout.split("\n\n"):
            fields = dict(re.findall(r"^(Package|Depends): (.*)$", stanza, re.M))
            if "Package" in fields:
                depends[fields["Package"]] = {x.strip().split()[0] for x in
                                              re.split(r"[,|]", fields.get("Depends", "")) if x.strip()}
        for dev in devs:
            if dev not in depends:
                return f"skipped (no apt metadata for {dev})"
            self.ok(DEV_TO_RUNTIME[dev][0] in depends[dev], "scripts/check_manifests.py",
                    f"apt: {dev} does not depend on {DEV_TO_RUNTIME[dev][0]} (Depends: "
                    f"{sorted(depends[dev])}): update DEV_TO_RUNTIME and the Dockerfile's runtime stage")
        return "checked"

    # ------------------------------------------------------------------ sweep job
    def check_sweep_job(self, rel, simulate=True):
        """The Indexed Job of `scripts/sweep.sh --k8s-job`: its objects, its pod, and (simulate)
        its script run for every index with a stub cotrain: index -> (config, seed, run dir) must
        cover configs x seeds once each, in sweep.sh's layout, and a finished run is not redone."""
        docs = self.load_yaml(rel)
        kinds = sorted(str(d.get("kind")) for d in docs if isinstance(d, dict))
        if not self.ok(kinds == ["ConfigMap", "Job"], rel, f"needs one ConfigMap and one Job, has {kinds}"):
            return
        cm = next(d for d in docs if d["kind"] == "ConfigMap")
        job = next(d for d in docs if d["kind"] == "Job")
        ann = (job.get("metadata") or {}).get("annotations") or {}
        names = [n for n in str(ann.get("cotrain/sweep-configs", "")).split(",") if n]
        seeds = int(ann.get("cotrain/sweep-seeds", 0))
        first = int(ann.get("cotrain/sweep-first-seed", 0))
        self.ok(names and seeds >= 1 and first >= 1, rel,
                "Job annotations cotrain/sweep-configs, -seeds, -first-seed missing or invalid")
        data = cm.get("data") or {}
        for n in names:
            if self.ok(f"{n}.yaml" in data, rel, f"ConfigMap has no key {n}.yaml for config {n}"):
                self.check_config_keys(f"{rel} ConfigMap key {n}.yaml", data[f"{n}.yaml"])
        spec = job.get("spec") or {}
        self.ok(spec.get("completionMode") == "Indexed", rel, "the Job needs completionMode: Indexed")
        total = len(names) * seeds
        self.ok(spec.get("completions") == total, rel,
                f"completions {spec.get('completions')} != configs x seeds = {total}")
        par = spec.get("parallelism")
        self.ok(isinstance(par, int) and 1 <= par <= max(total, 1), rel,
                f"parallelism {par} must be in 1..completions")
        self.ok(isinstance(spec.get("backoffLimit"), int), rel, "the Job needs a backoffLimit")
        pod = (spec.get("template") or {}).get("spec") or {}
        self.ok(pod.get("restartPolicy") in ("Never", "OnFailure"), rel,
                "restartPolicy must be Never or OnFailure")
        ctrs = pod.get("containers") or []
        if not self.ok(len(ctrs) == 1, rel, "the pod needs exactly one container"):
            return
        ctr = ctrs[0]
        where = f"{rel} Job/{job['metadata'].get('name')} container {ctr.get('name')}"
        self.check_container_hardening(where, pod, ctr)
        env = {e.get("name"): str(e.get("value")) for e in ctr.get("env") or []}
        vols = {v.get("name"): v for v in pod.get("volumes") or []}
        mounts = {str(m.get("mountPath")).rstrip("/"): m.get("name") for m in ctr.get("volumeMounts") or []}
        res_vol = vols.get(mounts.get(env.get("COTRAIN_RESULTS", "").rstrip("/")), {})
        self.ok("persistentVolumeClaim" in res_vol, where,
                f"COTRAIN_RESULTS {env.get('COTRAIN_RESULTS')} is not mounted from a PersistentVolumeClaim")
        cfg_vol = vols.get(mounts.get(env.get("COTRAIN_CONFIGS", "").rstrip("/")), {})
        self.ok((cfg_vol.get("configMap") or {}).get("name") == cm["metadata"].get("name"), where,
                f"COTRAIN_CONFIGS {env.get('COTRAIN_CONFIGS')} is not the ConfigMap {cm['metadata'].get('name')}")
        self.ok(env.get("COTRAIN_SWEEP_CONFIGS", "").split() == names and
                env.get("COTRAIN_SWEEP_SEEDS") == str(seeds) and
                env.get("COTRAIN_SWEEP_FIRST_SEED") == str(first), where,
                "the container's COTRAIN_SWEEP_* env differs from the Job's annotations")
        argv = [str(x) for x in ctr.get("command") or []]
        if not self.ok(argv[:2] == ["/bin/bash", "-c"] and len(argv) == 3, where,
                       "command must be /bin/bash -c SCRIPT"):
            return
        if simulate and self.ok(shutil.which("bash"), where, "bash not found to run the pod's script"):
            self.simulate_sweep_pods(where, argv[2], env, names, seeds, first, total)

    def simulate_sweep_pods(self, where, script, env, names, seeds, first, total):
        with tempfile.TemporaryDirectory() as t:
            bindir, results = os.path.join(t, "bin"), os.path.join(t, "results")
            os.makedirs(bindir)
            stub = os.path.join(bindir, "cotrain")
            with open(stub, "w", encoding="utf-8") as f:  # records its arguments, "exports"
                f.write('#!/bin/bash\nset -eu\necho "$*" >> "$STUB_LOG"\n'
                        'while [[ $# -gt 0 ]]; do [[ $1 == --run-dir ]] && d=$2; shift; done\n'
                        'mkdir -p "$d/export"; touch "$d/export/observer.pt" "$d/export/target.pt"\n')
            os.chmod(stub, 0o755)
            log = os.path.join(t, "calls.log")
            base = dict(os.environ, **env)
            base.update(COTRAIN_RESULTS=results, COTRAIN_CONFIGS="/cfg", STUB_LOG=log,
                        PATH=bindir + os.pathsep + os.environ.get("PATH", ""))

            def run(i):
                return subprocess.run(["bash", "-c", script], env=dict(base, JOB_COMPLETION_INDEX=str(i)),
                                      capture_output=True, text=True, timeout=60)
            for i in range(total):
                p = run(i)
                self.ok(p.returncode == 0, where, f"the pod's script fails for index {i}: {p.stderr.strip()[-200:]}")
            calls = open(log, encoding="utf-8").read().splitlines() if os.path.exists(log) else []
            got = set()
            for c in calls:
                fl = self.flags(c.split()[1:])
                got.add((fl.get("--config"), fl.get("--seed"), fl.get("--run-dir")))
            want = {(f"/cfg/{n}.yaml", str(first - 1 + k), os.path.join(results, n, "runs", f"run-{k}"))
                    for n in names for k in range(1, seeds + 1)}
            self.ok(len(calls) == total and got == want, where,
                    f"index -> (config, seed, run dir) does not cover configs x seeds once each in "
                    f"sweep.sh's runs/run-K layout: missing {sorted(want - got)[:3]}, extra {sorted(got - want)[:3]}")
            p = run(0)
            after = open(log, encoding="utf-8").read().splitlines() if os.path.exists(log) else []
            self.ok(p.returncode == 0 and len(after) == len(calls), where,
                    "a restarted pod trains an already exported run again")
            p = run(total)
            self.ok(p.returncode != 0, where, f"index {total} (beyond the sweep) does not fail")

    def guarded(self, fn, *args):
        """Runs one group of checks; a file so malformed that a check trips over it is a failure
        with a message, not a traceback."""
        try:
            return fn(*args)
        except Exception as e:  # noqa: BLE001
            self.ok(False, fn.__name__, f"a file lacks a field the checks expect or has the wrong "
                    f"type ({type(e).__name__}: {e})")
            return None

    def run_all(self, apt=True, entrypoints=True):
        deps = self.guarded(self.deps_packages) or []
        self.guarded(self.check_dockerfile, deps)
        self.guarded(self.check_compose)
        self.guarded(self.check_k8s)
        if entrypoints:
            self.guarded(self.check_entrypoints)
        return (self.guarded(self.check_apt, deps) or "failed") if apt else "not run"


# ---------------------------------------------------------------------- self-tests
def sub(rel, old, new, count=1):
    def f(root):
        p = os.path.join(root, rel)
        text = open(p, encoding="utf-8").read()
        if old not in text:
            raise AssertionError(f"mutation does not apply: '{old}' not in {rel}")
        with open(p, "w", encoding="utf-8") as fh:
            fh.write(text.replace(old, new, count))
    f.rel = rel
    return f


def regex_sub(rel, pattern, new):
    def f(root):
        p = os.path.join(root, rel)
        text = open(p, encoding="utf-8").read()
        out, n = re.subn(pattern, new, text, count=1, flags=re.M | re.S)
        if n == 0:
            raise AssertionError(f"mutation does not apply: /{pattern}/ not in {rel}")
        with open(p, "w", encoding="utf-8") as fh:
            fh.write(out)
    f.rel = rel
    return f


K = "docker/k8s/"
MUTATIONS = [
    ("ConfigMap trains another config", sub(K + "configmap.yaml", "fixed_probability: 0.25",
                                            "fixed_probability: 0.35"), "differs from configs/default.yaml"),
    ("runtime stage not Debian 12", sub("docker/Dockerfile", "FROM debian:12-slim AS runtime",
                                        "FROM ubuntu:22.04 AS runtime"), "debian:12"),
    ("single stage", regex_sub("docker/Dockerfile", r"^FROM debian:12-slim AS runtime\n", ""),
     "multi-stage"),
    ("no USER", regex_sub("docker/Dockerfile", r"^USER .*\n", ""), "no USER"),
    ("USER root", regex_sub("docker/Dockerfile", r"^USER .*$", "USER root"), "is root"),
    ("deps.sh not run", sub("docker/Dockerfile", "RUN ./scripts/deps.sh &&", "RUN true &&"),
     "COTRAIN_PACKAGES"),
    ("build.sh with other CMake options", sub("docker/Dockerfile", "./scripts/build.sh",
                                              "./scripts/build.sh -DCOTRAIN_WITH_TORCH=OFF"),
     "extra CMake options"),
    ("-dev package in runtime", sub("docker/Dockerfile", "libtorch1.13 libopenblas0-pthread",
                                    "libtorch1.13 libtorch-dev libopenblas0-pthread"), "libtorch-dev"),
    ("runtime library missing", sub("docker/Dockerfile", "libyaml-cpp0.7 \\", "\\"), "libyaml-cpp0.7"),
    ("new library in deps.sh", sub("scripts/deps.sh", "libyaml-cpp-dev", "libyaml-cpp-dev libzmq3-dev"),
     "libzmq3-dev"),
    ("actor binary not copied", sub("docker/Dockerfile", "/out/bin/cotrain-actor /out/bin/cotrain /usr",
                                    "/out/bin/cotrain /usr"), "cotrain-actor"),
    ("configs not copied", regex_sub("docker/Dockerfile", r"^COPY configs/.*\n", ""), "configs/"),
    ("broken YAML", sub(K + "learner-service.yaml", "  type: ClusterIP", "  type: [ClusterIP"), "parse"),
    ("manifest not in kustomization", sub(K + "kustomization.yaml", "  - networkpolicy.yaml\n", ""),
     "not listed"),
    ("Service targetPort differs", sub(K + "learner-service.yaml", "targetPort: 50051", "targetPort: 50052"),
     "targetPort"),
    ("readiness probe missing", regex_sub(K + "learner-statefulset.yaml",
                                          r"^          readinessProbe:\n(            .*\n)+", ""),
     "readinessProbe"),
    ("liveness probe on another port", regex_sub(K + "learner-statefulset.yaml",
                                                 r"(livenessProbe:\n            grpc:\n              port:) 8081",
                                                 r"\1 50051"), "livenessProbe grpc port"),
    ("TLS without a health port", sub(K + "learner-statefulset.yaml", "            - --health-addr\n            - 0.0.0.0:8081\n", ""),
     "needs --health-addr"),
    ("actor dials another port", sub(K + "actor-deployment.yaml", "cotrain-learner:50051",
                                     "cotrain-learner:50052"), "port"),
    ("actor dials unknown host", sub(K + "actor-deployment.yaml", "cotrain-learner:50051",
                                     "learner:50051"), "not a (ClusterIP) Service"),
    ("actor with a fixed seed", sub(K + "actor-deployment.yaml", '            - "8"\n',
                                    '            - "8"\n            - --seed\n            - "1"\n'), "--seed"),
    ("actor replicas missing", regex_sub(K + "actor-deployment.yaml", r"^  replicas: 4\n", ""), "replicas"),
    ("two learners, one rank", sub(K + "learner-statefulset.yaml", "  replicas: 1", "  replicas: 2"),
     "COTRAIN_WORLD_SIZE"),
    ("two ranks, actors know one", lambda r: [sub(K + "learner-statefulset.yaml", "  replicas: 1", "  replicas: 2")(r),
                                              sub(K + "learner-statefulset.yaml",
                                                  '# learner ranks: = replicas\n              value: "1"',
                                                  '# learner ranks: = replicas\n              value: "2"')(r)],
     "COTRAIN_LEARNER_RANKS"),
    ("ranks start one by one", sub(K + "learner-statefulset.yaml", "podManagementPolicy: Parallel",
                                   "podManagementPolicy: OrderedReady"), "Parallel"),
    ("not-ready ranks unnamed", sub(K + "learner-service.yaml", "  publishNotReadyAddresses: true\n", ""),
     "publishNotReadyAddresses"),
    ("metrics not annotated", sub(K + "actor-deployment.yaml", 'prometheus.io/port: "9100"',
                                  'prometheus.io/port: "9200"'), "prometheus.io/port"),
    ("learner metrics port closed", regex_sub(K + "learner-statefulset.yaml",
                                              r"^            - name: metrics\n              containerPort: 9100\n"
                                              r"              protocol: TCP\n", ""), "--metrics-addr port"),
    ("entrypoint rank unchecked", sub("docker/learner-entrypoint.sh", 'if [ "$rank" -ge "$world" ]; then',
                                      'if false; then'), "replicas"),
    ("compose ranks differ", sub("docker/compose.yaml", "COTRAIN_LEARNER_RANKS: ${COTRAIN_LEARNERS:-1}",
                                 "COTRAIN_LEARNER_RANKS: 2"), "COTRAIN_LEARNER_RANKS"),
    ("run dir not on the PVC", sub(K + "learner-statefulset.yaml", "            - name: run\n"
                                   "              mountPath: /var/lib/cotrain/run",
                                   "            - name: run\n              mountPath: /var/lib/cotrain/other"),
     "PersistentVolumeClaim"),
    ("config not from the ConfigMap", sub(K + "learner-statefulset.yaml", "name: cotrain-config",
                                          "name: cotrain-cfg"), "ConfigMap"),
    ("unknown config key", sub(K + "configmap.yaml", "fov:", "field_of_view:"), "unknown key"),
    ("token not from a Secret", regex_sub(K + "actor-deployment.yaml",
                                          r"^            - name: token\n              mountPath: /etc/cotrain/token\n"
                                          r"              readOnly: true\n", ""), "--token-file"),
    ("TLS secret undefined", sub(K + "kustomization.yaml", "name: cotrain-learner-tls", "name: tls"),
     "not defined"),
    ("secret material committed", lambda r: open(os.path.join(r, K, "leak.yaml"), "w").write(
        "apiVersion: v1\nkind: Secret\nmetadata:\n  name: leak\nstringData:\n  token: hunter2\n"),
     "secret material"),
    ("runs as root", sub(K + "learner-statefulset.yaml", "runAsNonRoot: true", "runAsNonRoot: false"),
     "non-root"),
    ("no limits", regex_sub(K + "actor-deployment.yaml", r"^            limits:\n(              .*\n)+", ""),
     "resources.limits"),
    ("manifest without metadata", sub(K + "networkpolicy.yaml", "metadata:\n  name: cotrain-learner\n", ""),
     "metadata.name"),
    ("ConfigMap not a mapping", sub(K + "configmap.yaml", "data:\n", "data: 3\nx:\n"), "check_k8s"),
    ("secrets in the build context", sub(".dockerignore", "docker/k8s/secrets/\n", ""), "docker/k8s/secrets/"),
    ("wrong image", sub(K + "actor-deployment.yaml", "image: cotrain", "image: nginx"), "image"),
    ("compose actor seed fixed", sub("docker/compose.yaml", '      - "8"\n',
                                     '      - "8"\n      - --seed\n      - "1"\n'), "--seed"),
    ("compose port mismatch", sub("docker/compose.yaml", "COTRAIN_LEARNER: cotrain-learner:50051",
                                  "COTRAIN_LEARNER: cotrain-learner:9"),
     "port"),
    ("compose runs as root", sub("docker/compose.yaml", 'user: "10001:10001"', 'user: "0:0"'), "non-root"),
    ("compose secret undeclared", sub("docker/compose.yaml", "  cotrain-ca:\n    file:", "  other:\n    file:"),
     "cotrain-ca"),
    ("entrypoint never resumes", sub("docker/learner-entrypoint.sh", 'set -- "$@" --resume', "true"),
     "--resume"),
    ("entrypoint resumes from partial", sub("docker/learner-entrypoint.sh", "[ -s \"$d/$f\" ] || ok=0", "true"),
     "partial checkpoint"),
    ("entrypoint DONE without the budget marker",
     sub("docker/learner-entrypoint.sh", '[ "$rc" = 0 ] && [ -e "$run_dir/BUDGET_REACHED" ]', '[ "$rc" = 0 ]'),
     "must not write DONE"),
    ("entrypoint keeps a stale budget marker",
     sub("docker/learner-entrypoint.sh", 'rm -f "$run_dir/BUDGET_REACHED"', "true"), "earlier start"),
    ("actor seeds all equal", sub("docker/actor-entrypoint.sh", '"$name" | cksum', '"x" | cksum'),
     "seeds must differ"),
]

COPY_PATHS = ["docker", "scripts/deps.sh", "scripts/build.sh", "configs", ".dockerignore"]


def expect_failure(problems, label, failures, expect, verbose):
    """A mutated copy must fail with a message containing `expect`; else a problem is recorded."""
    hits = [f for f in failures if expect in f]
    if not hits:
        problems.append(f"{label}: the checks did not fail with '{expect}' (failures: {failures or 'none'})")
    elif verbose:
        print(f"  {label}: fails as it must: {hits[0]}")


def self_test(root, verbose):
    problems = []
    for name, mutate, expect in MUTATIONS:
        with tempfile.TemporaryDirectory() as t:
            for rel in COPY_PATHS:
                src, dst = os.path.join(root, rel), os.path.join(t, rel)
                os.makedirs(os.path.dirname(dst), exist_ok=True)
                if os.path.isdir(src):
                    shutil.copytree(src, dst, symlinks=True)
                elif os.path.exists(src):
                    shutil.copy2(src, dst)
            try:
                mutate(t)
            except (AssertionError, OSError) as e:
                problems.append(f"self-test '{name}': {e}")
                continue
            c = Checks(t)
            c.run_all(apt=False, entrypoints=getattr(mutate, "rel", "").endswith(".sh"))
            expect_failure(problems, f"self-test '{name}'", c.failures, expect, verbose)
    return problems


# Mutations of an emitted sweep Job (text -> text) and the failure each must cause.
SWEEP_MUTATIONS = [
    ("not indexed", lambda t: t.replace("completionMode: Indexed", "completionMode: NonIndexed"), "Indexed"),
    ("one completion short", lambda t: re.sub(r"completions: (\d+)", lambda m: f"completions: {int(m.group(1)) - 1}", t, count=1),
     "completions"),
    ("seeds shifted", lambda t: t.replace("seed=$(( COTRAIN_SWEEP_FIRST_SEED - 1 + k ))",
                                          "seed=$(( COTRAIN_SWEEP_FIRST_SEED + k ))"), "does not cover"),
    ("retrains finished runs", lambda t: t.replace("already trained\"; exit 0", "already trained\""),
     "already exported"),
    ("results not on a claim", lambda t: re.sub(r"persistentVolumeClaim:\n\s+claimName: \S+", "emptyDir: {}", t, count=1),
     "PersistentVolumeClaim"),
]


def sweep_self_test(root, path, verbose):
    problems = []
    text = open(path, encoding="utf-8").read()
    for name, mutate, expect in SWEEP_MUTATIONS:
        mutated = mutate(text)
        if mutated == text:
            problems.append(f"sweep self-test '{name}': mutation does not apply")
            continue
        with tempfile.TemporaryDirectory() as t:
            p = os.path.join(t, "job.yaml")
            with open(p, "w", encoding="utf-8") as f:
                f.write(mutated)
            c = Checks(root)
            c.guarded(c.check_sweep_job, p)
            expect_failure(problems, f"sweep self-test '{name}'", c.failures, expect, verbose)
    return problems


CONFIGMAP_HEADER = """\
# The training configuration, mounted into the learner at /etc/cotrain/config/cotrain.yaml and
# passed by --config. It is configs/default.yaml, whole, so that a cluster run trains what
# ./scripts/train.sh trains; scripts/check_manifests.py fails when the two differ. Written by
# `scripts/check_manifests.py --write-configmap`: change configs/default.yaml, regenerate, `kubectl
# apply -k docker/k8s`, then restart the learner (`kubectl -n cotrain rollout restart
# statefulset/cotrain-learner`): it resumes from its checkpoint.
apiVersion: v1
kind: ConfigMap
metadata:
  name: cotrain-config
data:
  cotrain.yaml: |
"""


def write_configmap(root):
    with open(os.path.join(root, "configs", "default.yaml"), encoding="utf-8") as f:
        text = f.read()
    body = "".join(("    " + line) if line.strip() else "\n" for line in text.splitlines(True))
    with open(os.path.join(root, "docker", "k8s", "configmap.yaml"), "w", encoding="utf-8") as f:
        f.write(CONFIGMAP_HEADER + body)


def main():
    ap = cli_common.Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    ap.add_argument("--no-self-test", action="store_true")
    ap.add_argument("--sweep-job", metavar="FILE",
                    help="check only FILE, a Job written by scripts/sweep.sh --k8s-job")
    ap.add_argument("--write-configmap", action="store_true",
                    help="write docker/k8s/configmap.yaml from configs/default.yaml and exit")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args()
    if a.write_configmap:
        write_configmap(os.path.abspath(a.root))
        return 0
    c = Checks(os.path.abspath(a.root), a.verbose)
    if a.sweep_job:
        c.guarded(c.check_sweep_job, os.path.abspath(a.sweep_job))
        summary = f"sweep job {a.sweep_job}: {c.passed} checks passed, {len(c.failures)} failed"
        mutations, run_self_test = SWEEP_MUTATIONS, lambda: sweep_self_test(
            c.root, os.path.abspath(a.sweep_job), a.verbose)
        label = "sweep self-tests"
    else:
        apt = c.run_all()
        summary = f"{c.passed} checks passed, {len(c.failures)} failed; apt metadata {apt}"
        mutations, run_self_test = MUTATIONS, lambda: self_test(c.root, a.verbose)
        label = "self-tests"
    for f in c.failures:
        print(f"FAIL {f}")
    print(f"check_manifests: {summary}")
    bad = bool(c.failures)
    if not a.no_self_test:
        problems = run_self_test()
        for p in problems:
            print(f"FAIL {p}")
        print(f"check_manifests: {len(mutations) - len(problems)}/{len(mutations)} {label} "
              "(mutated copies) failed as they must")
        bad = bad or bool(problems)
    return 1 if bad else 0


if __name__ == "__main__":
    cli_common.run(main)
