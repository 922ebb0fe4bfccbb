#!/usr/bin/python3
"""Debian's Prometheus server scrapes a short cotrain-learner + cotrain-actor run.

A learner and one actor run with --metrics-addr 127.0.0.1:0 (each logs the port it got); a real
`prometheus` with a 1 s scrape interval scrapes both. The test asks Prometheus's HTTP API
(/api/v1/query) for the samples of cotrain_learner_env_steps_trained_total and of
cotrain_actor_env_steps_sent_total over the last minute and requires each to have risen between two
scrapes, and `up` to be 1 for both jobs; then `promtool check metrics` must report nothing about
either exposition (the text format, counter names ending in _total, units in names, ...).

Without `prometheus` or `promtool` (Debian packages prometheus) it prints why and exits 77, which
ctest reports as skipped (SKIP_RETURN_CODE), never as passed.
"""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "tests", "testing"))
from tiny_config import tiny_config  # noqa: E402
BIN = os.environ.get("COTRAIN_BIN", os.path.join(ROOT, "build", "bin"))
SKIP = 77
DEADLINE_S = 45  # for each condition waited for

CONFIG = tiny_config(checkpoint_every=1000)

PROMETHEUS_CONFIG = """\
global:
  scrape_interval: 1s
  scrape_timeout: 1s
scrape_configs:
  - job_name: cotrain-learner
    static_configs:
      - targets: ["127.0.0.1:{learner}"]
  - job_name: cotrain-actor
    static_configs:
      - targets: ["127.0.0.1:{actor}"]
"""


def fail(what, *logs):
    print("FAIL:", what)
    for path in logs:
        try:
            with open(path, errors="replace") as f:
                print(f"--- {os.path.basename(path)} (end):\n" + f.read()[-3000:])
        except OSError:
            pass
    sys.exit(1)


def ok(what):
    print("ok:", what)


def wait_until(cond, what, *logs):
    """cond() until it returns something true, within DEADLINE_S; its value."""
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    fail(f"{what} (not within {DEADLINE_S} s)", *logs)


def logged_port(log, pattern):
    try:
        with open(log, errors="replace") as f:
            m = re.search(pattern, f.read())
    except OSError:
        return None
    return int(m.group(1)) if m else None


def free_loopback_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get(url, timeout=5):
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.read().decode()
    except OSError:
        return None


def query(prom_port, q):
    """The result list of an instant query, or None while Prometheus does not answer."""
    body = get(f"http://127.0.0.1:{prom_port}/api/v1/query?" + urllib.parse.urlencode({"query": q}))
    if body is None:
        return None
    r = json.loads(body)
    return r["data"]["result"] if r.get("status") == "success" else None


def rose(prom_port, metric, job):
    """True once Prometheus holds two scrapes of `metric` (of `job`) with a larger later value."""
    res = query(prom_port, f'{metric}{{job="{job}"}}[1m]')
    if not res:
        return False
    values = [float(v) for _, v in res[0]["values"]]
    return len(values) >= 2 and values[-1] > values[0] and values


def main():
    for tool in ("prometheus", "promtool"):
        if shutil.which(tool) is None:
            print(f"skipped: no `{tool}` (Debian package prometheus)")
            return SKIP
    for exe in ("cotrain-learner", "cotrain-actor"):
        if not os.access(os.path.join(BIN, exe), os.X_OK):
            fail(f"{exe} is not built in {BIN}")
    procs = []
    with tempfile.TemporaryDirectory() as d:
        try:
            return run(d, procs)
        finally:
            for p in reversed(procs):
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
            for p in reversed(procs):
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def start(procs, argv, log):
    out = open(log, "w")
    procs.append(subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL))
    out.close()
    return procs[-1]


def run(d, procs):
    t0 = time.monotonic()
    cfg = os.path.join(d, "tiny.yaml")
    with open(cfg, "w") as f:
        f.write(CONFIG)
    llog, alog, plog = (os.path.join(d, n) for n in ("learner.log", "actor.log", "prometheus.log"))
    port_file = os.path.join(d, "port")
    metrics_line = r"Prometheus metrics \(plaintext, no token\) on \S+ \(port (\d+)\)"
    start(procs, [os.path.join(BIN, "cotrain-learner"), "--config", cfg, "--run-dir",
                  os.path.join(d, "run"), "--listen", "127.0.0.1:0", "--port-file", port_file,
                  "--metrics-addr", "127.0.0.1:0", "--steps", "100000000", "--seed", "1"], llog)
    lport = wait_until(lambda: logged_port(port_file, r"(\d+)"), "the learner listens", llog)
    lmetrics = wait_until(lambda: logged_port(llog, metrics_line), "the learner's metrics port", llog)
    start(procs, [os.path.join(BIN, "cotrain-actor"), "--learner", f"127.0.0.1:{lport}", "--envs",
                  "8", "--seed", "2", "--metrics-addr", "127.0.0.1:0"], alog)
    ametrics = wait_until(lambda: logged_port(alog, metrics_line), "the actor's metrics port", alog)
    ok(f"learner metrics on port {lmetrics}, actor metrics on port {ametrics}")

    pcfg = os.path.join(d, "prometheus.yml")
    with open(pcfg, "w") as f:
        f.write(PROMETHEUS_CONFIG.format(learner=lmetrics, actor=ametrics))
    pport = free_loopback_port()
    start(procs, ["prometheus", f"--config.file={pcfg}",
                  f"--storage.tsdb.path={os.path.join(d, 'tsdb')}",
                  f"--web.listen-address=127.0.0.1:{pport}"], plog)

    def both_up():
        res = query(pport, "up")
        return res is not None and len(res) == 2 and all(r["value"][1] == "1" for r in res) and res

    up = wait_until(both_up, "Prometheus scrapes both targets (up == 1)", plog, llog, alog)
    ok("up == 1 for " + ", ".join(sorted(r["metric"]["job"] for r in up)))
    for metric, job in (("cotrain_learner_env_steps_trained_total", "cotrain-learner"),
                        ("cotrain_actor_env_steps_sent_total", "cotrain-actor"),
                        ("process_cpu_seconds_total", "cotrain-learner")):
        values = wait_until(lambda: rose(pport, metric, job),
                            f"{metric} rose between two scrapes in Prometheus", plog, llog, alog)
        ok(f"{metric} in Prometheus: {values[0]:g} -> {values[-1]:g} over {len(values)} scrapes")
    rate = query(pport, 'rate(cotrain_learner_env_steps_trained_total[10s])')
    if not rate or not float(rate[0]["value"][1]) > 0:
        fail(f"rate() of the trained env steps is not positive: {rate}", llog)
    ok(f"rate(cotrain_learner_env_steps_trained_total[10s]) = {float(rate[0]['value'][1]):.0f}/s")

    for name, port in (("learner", lmetrics), ("actor", ametrics)):
        text = get(f"http://127.0.0.1:{port}/metrics")
        if not text:
            fail(f"no exposition from the {name}", llog, alog)
        p = subprocess.run(["promtool", "check", "metrics"], input=text, capture_output=True,
                           text=True, timeout=60)
        report = (p.stdout + p.stderr).strip()
        if p.returncode != 0 or report:
            fail(f"promtool check metrics on the {name}'s exposition (exit {p.returncode}):\n"
                 f"{report}\n--- exposition:\n{text[:4000]}")
        ok(f"promtool check metrics: nothing to report on the {name}'s "
           f"{len(text.splitlines())} lines")
    ok(f"done in {time.monotonic() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
