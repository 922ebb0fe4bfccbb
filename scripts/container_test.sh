#!/usr/bin/env bash
# The images, built and run: builds the cotrain image with podman from docker/Dockerfile.prebuilt
# (the runtime stage of docker/Dockerfile, but from the binaries already built in COTRAIN_BIN),
# runs a learner and two actors as containers the way docker/compose.yaml does (the image's
# entrypoints, TLS and a token as compose secrets, uid 10001, read-only root, no capabilities), and
# trains a short run. From the host it checks: /metrics of the learner (while it waits for the
# actors and while it trains) and of each actor has cotrain_ lines; the actors get different
# seeds; the learner exits 0 with RUN/DONE, the checkpoints, metrics.csv and export/observer.pt and
# target.pt, which `cotrain eval` loads on the host; a second start of the learner on the finished
# run dir exits 0 at once (learner-entrypoint.sh). Exit 0 = passed, 1 = failed,
# 77 = podman cannot run here (not root, no podman or no runc).
#
# The libraries: the image gets the binaries' `ldd` closure copied from the host, not apt-get
# (measured on a 2-core machine: with --apt, apt-get install of the runtime packages from the
# Debian mirror took 97-109 s per build and made a 1.3 GB image; the closure copy takes seconds,
# needs no network and makes a 0.67 GB image).
# The base image is Debian 12 minbase made by debootstrap from the host's Debian mirror and
# imported with `podman import` (no registry needed). Its tarball is cached in CACHE (90-125 s
# to make on a 2-core machine); everything else (podman storage, images, containers, run dir) lives in CACHE/work,
# is removed on exit (also on failure) and at the start of the next run (a killed run's too).
# The containers use the host network (podman run --network host, --runtime runc), on free ports.
#
# Usage: scripts/container_test.sh [--steps N] [--timeout SECONDS] [--apt] [--keep]
#   --steps N        the run's environment step budget, >= 1024 (default 2048: 4 iterations of
#                    512; the learner waits 0.75 s after each, so that every container is scraped)
#   --timeout S      deadline of the training run (default 120)
#   --apt            the image's libraries from apt-get install (Debian mirror) of the packages that
#                    docker/Dockerfile's runtime stage lists, not the host's: checks that list
#   --keep           keep CACHE/work (run dir, logs, podman storage) for a look afterwards
# Environment: COTRAIN_BIN (default build/bin), COTRAIN_CONTAINER_CACHE (default
# build/container), COTRAIN_DEBIAN_MIRROR (default: the host's apt source for Debian).
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${COTRAIN_BIN:-$ROOT/build/bin}"
[[ "$BIN" = /* ]] || BIN="$ROOT/$BIN"
CACHE="${COTRAIN_CONTAINER_CACHE:-$ROOT/build/container}"
[[ "$CACHE" = /* ]] || CACHE="$ROOT/$CACHE"
STEPS=2048
TIMEOUT=120
KEEP=0
APT=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --steps) [[ $# -ge 2 ]] || { echo "container_test: --steps needs a value" >&2; exit 2; }
             STEPS=$2; shift 2 ;;
    --timeout) [[ $# -ge 2 ]] || { echo "container_test: --timeout needs a value" >&2; exit 2; }
               TIMEOUT=$2; shift 2 ;;
    --apt) APT=1; shift ;;
    --keep) KEEP=1; shift ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) echo "container_test: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
for v in "$STEPS" "$TIMEOUT"; do
  [[ "$v" =~ ^[1-9][0-9]*$ ]] || { echo "container_test: '$v' is not a positive integer" >&2; exit 2; }
done
# Two iterations at least: the learner is scraped after its first.
((STEPS >= 1024)) || { echo "container_test: --steps $STEPS is under 1024 (two iterations of 512)" >&2; exit 2; }

# --- can podman run here? (skip, exit 77, only for these)
if [[ $(id -u) -ne 0 ]]; then
  echo "container_test: needs root (podman with runc and a private storage); not run" >&2
  exit 77
fi
for tool in podman runc; do
  if ! command -v "$tool" >/dev/null; then
    echo "container_test: no $tool (scripts/deps.sh installs it); not run" >&2
    exit 77
  fi
done
for b in cotrain-learner cotrain-actor cotrain; do
  [[ -x "$BIN/$b" ]] || { echo "container_test: $BIN/$b missing (build first)" >&2; exit 2; }
done

T0=$SECONDS
log() { printf 'container_test: [%3ds] %s\n' "$((SECONDS - T0))" "$*" >&2; }
fail() { echo "container_test: FAILED: $*" >&2; exit 1; }

mkdir -p "$CACHE"
exec 9>"$CACHE/lock"
# One run at a time per cache; a killed run's children (debootstrap, podman build) hold the lock
# until they end, and are waited for.
if ! flock -n 9; then
  log "waiting for $CACHE/lock (another container_test, or what a killed one started)"
  flock -w 600 9 || fail "$CACHE/lock still held after 600 s"
fi

WORK="$CACHE/work"
STORE="$WORK/storage"
CONF="$CACHE/containers.conf"
# Host network, runc, cgroupfs (no systemd needed), no default ulimits (they cannot be raised in
# every sandbox), file events and logs.
cat >"$CONF" <<'EOF'
[containers]
default_ulimits = []
netns = "host"
log_driver = "k8s-file"
[engine]
cgroup_manager = "cgroupfs"
events_logger = "file"
runtime = "runc"
EOF
# Only these two files configure podman here (none of /etc/containers or ~/.config).
cat >"$CACHE/storage.conf" <<EOF
[storage]
driver = "overlay"
graphroot = "$STORE/root"
runroot = "$STORE/run"
EOF
export CONTAINERS_CONF="$CONF" CONTAINERS_STORAGE_CONF="$CACHE/storage.conf"
# (9>&-: the containers' conmon processes must not inherit the lock, or a killed run's containers
# would hold it.)
pm() {
  podman --root "$STORE/root" --runroot "$STORE/run" --tmpdir "$STORE/tmp" \
    --storage-driver overlay "$@" 9>&-
}

# Unmounts whatever is mounted below $1 (deepest first), then removes it, never leaving its file
# system (a killed debootstrap or podman may leave proc, sys or overlay mounts inside).
remove_tree() {
  local dir=$1 m
  [[ -e "$dir" ]] || return 0
  while read -r m; do
    umount -l "$m" 2>/dev/null || true
  done < <(findmnt -rn -o TARGET | awk -v d="$dir" 'index($0, d "/") == 1 || $0 == d' | sort -r)
  rm -rf --one-file-system "$dir"
}

# Stops and removes every container and image of $STORE (this run's or a killed run's), then the
# whole work tree.
clean_work() {
  if [[ -d "$STORE/root" ]]; then  # the images go with the storage
    pm rm -af -t 0 >/dev/null 2>&1 || true
  fi
  remove_tree "$WORK"
}

show_logs() {
  local c
  for c in ct-learner ct-actor-1 ct-actor-2; do
    if pm container exists "$c" 2>/dev/null; then
      echo "---- podman logs $c (last 40 lines)" >&2
      pm logs "$c" 2>&1 | tail -n 40 >&2 || true
    fi
  done
}

teardown() {
  local rc=$?
  trap - EXIT INT TERM
  [[ $rc -eq 0 ]] || show_logs
  if [[ $KEEP = 1 ]]; then
    log "kept $WORK (podman storage: $STORE)"
  else
    clean_work
    log "removed $WORK"
  fi
  exit "$rc"
}

if [[ -e "$WORK" || -e "$CACHE/rootfs.tmp" ]]; then
  log "removing what a previous run left in $CACHE"
  clean_work
  remove_tree "$CACHE/rootfs.tmp"
fi
mkdir -p "$WORK" "$STORE/tmp"
trap teardown EXIT
trap 'exit 130' INT TERM

# --- base image: Debian 12 minbase (cached tarball, else debootstrap)
mirror() {
  if [[ -n "${COTRAIN_DEBIAN_MIRROR:-}" ]]; then echo "$COTRAIN_DEBIAN_MIRROR"; return; fi
  local m=""
  if [[ -r /etc/apt/sources.list.d/debian.sources ]]; then
    m=$(awk '/^URIs:/ {for (i = 2; i <= NF; i++) if ($i !~ /security/) {print $i; exit}}' \
          /etc/apt/sources.list.d/debian.sources)
  fi
  if [[ -z "$m" && -r /etc/apt/sources.list ]]; then
    m=$(awk '$1 == "deb" && $0 !~ /security/ {for (i = 2; i <= NF; i++) if ($i ~ /^[a-z]+:/) {print $i; exit}}' \
          /etc/apt/sources.list)
  fi
  echo "${m:-http://deb.debian.org/debian}"
}
BASE_TAR="$CACHE/debian-bookworm-minbase.tar"
if [[ ! -s "$BASE_TAR" ]]; then
  command -v debootstrap >/dev/null || fail "no debootstrap to make the base image (scripts/deps.sh installs it)"
  M=$(mirror)
  log "making the base image: debootstrap --variant=minbase bookworm $M"
  remove_tree "$CACHE/rootfs.tmp"
  if ! debootstrap --variant=minbase bookworm "$CACHE/rootfs.tmp" "$M" >"$WORK/debootstrap.log" 2>&1; then
    tail -n 20 "$WORK/debootstrap.log" >&2
    remove_tree "$CACHE/rootfs.tmp"
    fail "debootstrap from $M failed (COTRAIN_DEBIAN_MIRROR sets the mirror)"
  fi
  rm -rf "$CACHE/rootfs.tmp"/var/cache/apt/archives/*.deb "$CACHE/rootfs.tmp"/var/lib/apt/lists/*
  tar --numeric-owner -C "$CACHE/rootfs.tmp" -cf "$BASE_TAR.part" .
  mv "$BASE_TAR.part" "$BASE_TAR"
  remove_tree "$CACHE/rootfs.tmp"
else
  log "base image from the cache: $BASE_TAR"
fi
pm import --quiet "$BASE_TAR" localhost/cotrain-base:bookworm >/dev/null ||
  fail "podman import of $BASE_TAR failed (remove it to make it again)"

# --- build context: binaries, their ldd closure (without the C library's own), configs, entrypoints
CTX="$WORK/context"
mkdir -p "$CTX/bin" "$CTX/lib" "$CTX/docker"
install -m 0755 "$BIN/cotrain-learner" "$BIN/cotrain-actor" "$BIN/cotrain" "$CTX/bin/"
cp -r "$ROOT/configs" "$CTX/configs"
cp "$ROOT/docker/learner-entrypoint.sh" "$ROOT/docker/actor-entrypoint.sh" "$CTX/docker/"
ldd "$CTX/bin/cotrain-learner" "$CTX/bin/cotrain-actor" "$CTX/bin/cotrain" >"$WORK/ldd.txt"
if grep -q 'not found' "$WORK/ldd.txt"; then
  grep 'not found' "$WORK/ldd.txt" >&2
  fail "the binaries in $BIN miss shared libraries on this host"
fi
PACKAGES=""
if [[ $APT = 1 ]]; then
  # The runtime stage's apt-get install list, read as scripts/check_manifests.py reads it.
  PACKAGES=$(/usr/bin/python3 -B - "$ROOT" <<'EOF'
import os
import sys
sys.path.insert(0, os.path.join(sys.argv[1], "scripts"))
from check_manifests import Checks
text = open(os.path.join(sys.argv[1], "docker", "Dockerfile")).read()
stages = []
for ins, args in Checks.dockerfile_instructions(text):
    if ins == "FROM":
        stages.append([])
    elif ins == "RUN" and stages:
        stages[-1] += Checks.apt_installs(args)
print(" ".join(stages[-1] if stages else []))
EOF
)
  [[ -n "$PACKAGES" ]] || fail "no apt-get install in the runtime stage of docker/Dockerfile"
  log "libraries: apt-get install $PACKAGES"
else
  awk '$2 == "=>" && $3 ~ /^\// {print $1, $3}' "$WORK/ldd.txt" | sort -u |
    while read -r soname path; do
      case "$soname" in  # the C library: BASE's own, of the same Debian release
        libc.so.*|libm.so.*|libdl.so.*|libpthread.so.*|librt.so.*|libresolv.so.*|libutil.so.*|ld-linux*) continue ;;
      esac
      real=$(readlink -f "$path")
      ln "$real" "$CTX/lib/$soname" 2>/dev/null || cp "$real" "$CTX/lib/$soname"  # a hard link saves I/O
    done
fi
log "context: $(find "$CTX/lib" -type f | wc -l) libraries, $(du -sm "$CTX" | cut -f1) MB"

# --- the image
IMAGE=localhost/cotrain:container-test
build_start=$SECONDS
if ! pm build --isolation chroot --layers=false --quiet -f "$ROOT/docker/Dockerfile.prebuilt" \
       --build-arg BASE=localhost/cotrain-base:bookworm --build-arg "RUNTIME_PACKAGES=$PACKAGES" -t "$IMAGE" "$CTX" >"$WORK/build.log" 2>&1; then
  tail -n 30 "$WORK/build.log" >&2
  fail "podman build -f docker/Dockerfile.prebuilt failed"
fi
log "built $IMAGE in $((SECONDS - build_start)) s ($(pm image inspect -f '{{.Size}}' "$IMAGE" | awk '{printf "%d MB", $1 / 1e6}'))"

# --- the run: config, secrets, run dir, ports
/usr/bin/python3 - "$ROOT/configs/default.yaml" "$WORK/cotrain.yaml" "$STEPS" <<'EOF'
import sys
import yaml
c = yaml.safe_load(open(sys.argv[1]))
c["train"].update(total_steps=int(sys.argv[3]), fragment_length=16, num_threads=1,
                  checkpoint_every=1)
c["ppo"].update(train_batch_size=512, sgd_minibatch_size=256, num_sgd_iter=2)
for agent in ("observer", "target"):
    c["ppo"][agent].update(num_sgd_iter=0, sgd_minibatch_size=0)
c["eval"]["every"] = 0
c["service"]["rollout_queue_fragments"] = 2
yaml.safe_dump(c, open(sys.argv[2], "w"), sort_keys=False)
EOF
SECRETS="$WORK/secrets"
"$ROOT/scripts/make_certs.sh" "$SECRETS" --hosts cotrain-learner >/dev/null
chown 10001:10001 "$SECRETS"/server.key "$SECRETS"/token
chmod 0644 "$SECRETS"/server.pem "$SECRETS"/ca.pem "$WORK/cotrain.yaml"
RUN="$WORK/run"
install -d -o 10001 -g 10001 -m 0750 "$RUN"
read -r MPORT APORT1 APORT2 < <(/usr/bin/python3 -c '
import socket
s = [socket.socket() for _ in range(3)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])')

# The learner sleeps this long after each iteration (a hidden testing flag; no CPU): the run lasts
# at least iterations x DELAY_MS, long enough to scrape every container while it trains.
DELAY_MS=750
HARDENING=(--user 10001:10001 --read-only --tmpfs /tmp --cap-drop ALL
           --security-opt no-new-privileges --network host)
secret() { echo "--volume=$SECRETS/$1:/run/secrets/$2:ro"; }
learner_args=(--config /etc/cotrain/config/cotrain.yaml --listen 127.0.0.1:0
              --port-file /var/lib/cotrain/run/port --run-dir /var/lib/cotrain/run
              --tls-cert /run/secrets/cotrain-tls-cert --tls-key /run/secrets/cotrain-tls-key
              --token-file /run/secrets/cotrain-token --metrics-addr "127.0.0.1:$MPORT"
              --wait-for-actors 2 --threads 1 --debug-train-delay-ms "$DELAY_MS")
start_learner() {
  pm run -d --name ct-learner --hostname cotrain-learner-0 "${HARDENING[@]}" \
    --volume "$WORK/cotrain.yaml:/etc/cotrain/config/cotrain.yaml:ro" \
    "$(secret server.pem cotrain-tls-cert)" "$(secret server.key cotrain-tls-key)" \
    "$(secret token cotrain-token)" --volume "$RUN:/var/lib/cotrain/run" \
    "$IMAGE" "${learner_args[@]}" >/dev/null
}
state() { pm inspect -f '{{.State.Status}}' "$1" 2>/dev/null || echo gone; }
exit_code() { pm inspect -f '{{.State.ExitCode}}' "$1"; }
# Polls "$@" every 0.2 s until it succeeds; fails after $2 seconds, or at once when container $1
# is no longer running.
wait_until() {
  local c=$1 limit=$2 what=$3
  shift 3
  local end=$((SECONDS + limit))
  until "$@"; do
    [[ $(state "$c") = running ]] || fail "$c stopped ($(state "$c"), exit $(exit_code "$c")) while waiting for $what"
    ((SECONDS < end)) || fail "no $what within ${limit}s"
    sleep 0.2
  done
}
# GET http://127.0.0.1:$1/metrics into $2; true when it has a line starting with cotrain_.
scrape() {
  /usr/bin/python3 - "$1" "$2" <<'EOF' 2>/dev/null
import sys
import urllib.request
body = urllib.request.urlopen("http://127.0.0.1:%s/metrics" % sys.argv[1], timeout=2).read()
open(sys.argv[2], "wb").write(body)
sys.exit(0 if any(l.startswith(b"cotrain_") for l in body.splitlines()) else 1)
EOF
}

log "learner: metrics on 127.0.0.1:$MPORT, $STEPS steps"
start_learner
wait_until ct-learner 60 "port file of the learner" test -s "$RUN/port"
PORT=$(cat "$RUN/port")
wait_until ct-learner 30 "cotrain_ metrics of the learner (waiting for actors)" \
  scrape "$MPORT" "$WORK/metrics-learner-waiting.txt"
log "learner listening on 127.0.0.1:$PORT (TLS, token); /metrics answers"

for i in 1 2; do
  aport=$([[ $i = 1 ]] && echo "$APORT1" || echo "$APORT2")
  pm run -d --name "ct-actor-$i" --hostname "cotrain-actor-$i" "${HARDENING[@]}" \
    --entrypoint /usr/local/bin/actor-entrypoint.sh \
    --add-host cotrain-learner:127.0.0.1 --env "COTRAIN_LEARNER=cotrain-learner:$PORT" \
    "$(secret ca.pem cotrain-ca)" "$(secret token cotrain-token)" \
    "$IMAGE" --envs 8 --threads 1 --tls-ca /run/secrets/cotrain-ca \
    --token-file /run/secrets/cotrain-token --metrics-addr "127.0.0.1:$aport" \
    --give-up-after 60 >/dev/null
done
log "actors started"

# Until the learner exits: scrape the learner and each actor until each has answered once; an
# actor that exits with an error fails at once (the learner would wait for it).
end=$((SECONDS + TIMEOUT))
scraped_learner=0 scraped_1=0 scraped_2=0
while [[ $(state ct-learner) = running ]]; do
  ((SECONDS < end)) || fail "the run did not finish within ${TIMEOUT}s (--timeout)"
  for i in 1 2; do
    if [[ $(state "ct-actor-$i") != running ]] && [[ $(exit_code "ct-actor-$i") != 0 ]]; then
      fail "actor $i exited $(exit_code "ct-actor-$i") while the learner ran"
    fi
  done
  # The learner once it has trained an iteration (its first checkpoint; checkpoint_every 1).
  if [[ $scraped_learner = 0 ]] && compgen -G "$RUN/checkpoints/ckpt-*" >/dev/null &&
     scrape "$MPORT" "$WORK/metrics-learner-training.txt"; then
    scraped_learner=1
  fi
  [[ $scraped_1 = 1 ]] || ! scrape "$APORT1" "$WORK/metrics-actor-1.txt" || scraped_1=1
  [[ $scraped_2 = 1 ]] || ! scrape "$APORT2" "$WORK/metrics-actor-2.txt" || scraped_2=1
  sleep 0.2
done
rc=$(exit_code ct-learner)
[[ $rc = 0 ]] || fail "the learner exited $rc"
[[ $scraped_learner = 1 ]] || fail "the learner's /metrics had no cotrain_ line while it trained"
for i in 1 2; do
  v=scraped_$i
  [[ ${!v} = 1 ]] || fail "actor $i's /metrics (127.0.0.1:$([[ $i = 1 ]] && echo "$APORT1" || echo "$APORT2")) had no cotrain_ line while it ran"
done
log "learner exited 0 after training; /metrics of the learner and both actors had cotrain_ lines"
for i in 1 2; do
  wait_until_exit_end=$((SECONDS + 30))
  while [[ $(state "ct-actor-$i") = running ]]; do
    ((SECONDS < wait_until_exit_end)) || fail "actor $i still runs 30 s after the learner exited"
    sleep 0.2
  done
  rc=$(exit_code "ct-actor-$i")
  [[ $rc = 0 ]] || fail "actor $i exited $rc"
done

# --- what the run left on the host
for f in DONE metrics.csv export/observer.pt export/target.pt; do
  [[ -s "$RUN/$f" ]] || fail "the run dir lacks $f"
done
compgen -G "$RUN/checkpoints/ckpt-*/COMPLETE" >/dev/null || fail "no complete checkpoint in the run dir"
seeds=$(for i in 1 2; do pm logs "ct-actor-$i" 2>&1 | sed -n 's/^actor-entrypoint: .*--seed \([0-9]*\).*/\1/p'; done | sort -u | wc -l)
[[ $seeds = 2 ]] || fail "the two actors did not get two different seeds from actor-entrypoint.sh"
if ! "$BIN/cotrain" eval --observer "ts:$RUN/export/observer.pt" --target "ts:$RUN/export/target.pt" \
       --episodes 2 --config "$WORK/cotrain.yaml" >"$WORK/eval.txt" 2>&1; then
  cat "$WORK/eval.txt" >&2
  fail "cotrain eval on the host cannot play the exported policies"
fi
log "exports load on the host (cotrain eval)"

# A restarted learner on the finished run exits 0 at once (learner-entrypoint.sh, DONE).
pm rm ct-learner >/dev/null
start_learner
wait_end=$((SECONDS + 30))
while [[ $(state ct-learner) = running ]]; do
  ((SECONDS < wait_end)) || fail "the learner started again on a finished run (DONE present)"
  sleep 0.2
done
rc=$(exit_code ct-learner)
[[ $rc = 0 ]] || fail "the learner restarted on a finished run exited $rc"
pm logs ct-learner 2>&1 | grep -q "is complete" || fail "the restarted learner did not report the run complete"
log "passed: image built, learner + 2 actors trained $STEPS steps in containers"
