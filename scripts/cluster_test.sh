#!/usr/bin/env bash
# Multi-host test on one machine: three network namespaces, a learner host and two actor
# hosts, each joined to a bridge in the root namespace by a veth pair (10.213.0.1 learner,
# .2 and .3 actors). The learner serves TLS with a token on its own address; the actors verify it
# against the CA of scripts/make_certs.sh and present the token from a file. Mid-run the first
# actor's link is cut for --cut seconds (longer than the learner's keepalive) and restored: the
# learner must mark that session lost while the link is down and count it, the actor must
# reconnect by itself and training must go on. At the end: learner and both actors exited 0, the
# export exists, and the bytes on each actor's link per env step and per weight update are printed.
# Then the learner's own link is cut: shorter than the actors' --give-up-after they keep retrying
# and reconnect; for good, they exit 3 and not before --give-up-after.
# Also checked: the learner refuses a plaintext non-loopback listen, and an actor with a wrong
# token is refused with UNAUTHENTICATED and gives up with a nonzero exit.
# Last, learner ranks (--world-size 2): rank 0 on the learner host, rank 1 on a fourth host
# (.4), each actor given both addresses with its own home rank; every rank and actor serves
# Prometheus metrics, scraped across the namespaces. Rank 1 is killed (SIGKILL) mid-run: rank 0
# must stop at once with an error naming rank 1, and both ranks restarted with --resume must
# finish the run from rank 0's checkpoint, with the actor whose rank died still retrying.
# Everything it made (namespaces, links, processes) is removed on exit, also on failure.
# Needs root (ip netns) and openssl. Exit 0 = passed, 77 = cannot run here (not root / no ip).
# Usage: scripts/cluster_test.sh [--steps S] [--envs E] [--cut SECONDS] [--out DIR]
#        [--config FILE] [--ranks-only]     (--ranks-only: the learner-ranks part alone)
# Environment: COTRAIN_BIN (default build/bin).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${COTRAIN_BIN:-$ROOT/build/bin}"
[[ "$BIN" = /* ]] || BIN="$ROOT/$BIN"
STEPS=600000           # >= 148 iterations of >= 0.25 s: the run outlasts the cut
DELAY_MS=250
ENVS=32
CUT=20                   # > the learner's keepalive (10 s ping + 5 s timeout)
OUT=""
CONFIG="$ROOT/configs/default.yaml"
RANKS_ONLY=0
# Bad input: one line on stderr, exit 2, before anything is made or started.
bad() { echo "cluster_test.sh: error: $*" >&2; exit 2; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --steps|--envs|--cut|--out|--config) [[ $# -ge 2 ]] || bad "$1 needs a value (see cluster_test.sh --help)" ;;&
    --steps) STEPS=$2; shift 2 ;;
    --envs) ENVS=$2; shift 2 ;;
    --cut) CUT=$2; shift 2 ;;
    --out) OUT=$2; shift 2 ;;
    --config) CONFIG=$2; shift 2 ;;
    --ranks-only) RANKS_ONLY=1; shift ;;
    -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;;
    *) bad "unknown argument '$1' (see cluster_test.sh --help)" ;;
  esac
done
whole() {  # NAME VALUE LEAST
  [[ "$2" =~ ^[0-9]{1,18}$ ]] && (( 10#$2 >= $3 )) ||
    bad "$1 must be a whole number $([[ $3 == 0 ]] && echo "0 or more" || echo "at least $3"), got '$2'"
}
whole --steps "$STEPS" 1
whole --envs "$ENVS" 1
whole --cut "$CUT" 0
[[ -f "$CONFIG" ]] || bad "config file '$CONFIG' not found"
[[ -z "$OUT" || ! -e "$OUT" || -d "$OUT" ]] || bad "--out '$OUT' exists and is not a directory"
if [[ $(id -u) -ne 0 ]] || ! command -v ip >/dev/null; then
  echo "cluster_test: needs root and iproute2 (ip netns); not run" >&2
  exit 77
fi
for b in cotrain-learner cotrain-actor cotrain; do
  [[ -x "$BIN/$b" ]] || bad "$BIN/$b missing (build first)"
done

P="ct$$"                 # prefix of every name made here (interface names are <= 15 chars)
NET=10.213.0
PORT=50051
OUT=${OUT:-$(mktemp -d /tmp/cotrain-cluster.XXXXXX)}
mkdir -p "$OUT"
RUN="$OUT/run"
rm -rf "$RUN"
PIDS=()

log() { echo "cluster_test: $*"; }
fail() { echo "cluster_test: FAIL: $*" >&2; exit 1; }

teardown() {
  local rc=$?
  trap - EXIT INT TERM
  for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  sleep 0.3
  for p in "${PIDS[@]}"; do kill -KILL "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  for h in l a1 a2 l2; do
    ip link del "${P}$h" 2>/dev/null || true
    ip netns del "${P}-$h" 2>/dev/null || true
  done
  ip link del "${P}br" 2>/dev/null || true
  if [[ $rc -ne 0 ]]; then
    echo "cluster_test: logs in $OUT" >&2
    for f in "$OUT"/*.log; do
      [[ -f "$f" ]] || continue
      echo "--- tail $f" >&2
      tail -n 15 "$f" >&2
    done
  fi
  exit $rc
}
trap teardown EXIT
trap 'exit 130' INT TERM

# --- the network: a bridge and one namespace per host -------------------------------------------
ip link add "${P}br" type bridge
ip link set "${P}br" up
i=1
for h in l a1 a2 l2; do
  ns="${P}-$h"
  ip netns add "$ns"
  ip link add "${P}$h" type veth peer name "${P}${h}p"
  ip link set "${P}${h}p" netns "$ns"
  ip -n "$ns" link set "${P}${h}p" name eth0
  ip -n "$ns" addr add "$NET.$i/24" dev eth0
  ip -n "$ns" link set eth0 up
  ip -n "$ns" link set lo up
  ip link set "${P}$h" master "${P}br"
  ip link set "${P}$h" up
  i=$((i + 1))
done
LADDR="$NET.1:$PORT"
log "namespaces ${P}-{l,a1,a2,l2} on $NET.0/24, learner at $LADDR"

# --- certificates and token ----------------------------------------------------------------------
"$ROOT/scripts/make_certs.sh" "$OUT/certs" --ips "$NET.1,$NET.4" >"$OUT/make_certs.log" 2>&1 \
  || fail "make_certs.sh failed (see $OUT/make_certs.log)"
CERTS="$OUT/certs"
for f in ca.pem server.pem server.key token; do
  [[ -s "$CERTS/$f" ]] || fail "make_certs.sh did not write $CERTS/$f"
done

in_ns() { local h=$1; shift; ip netns exec "${P}-$h" "$@"; }

wait_for() {  # seconds, then a condition (a command) to wait for
  local limit=$1 t0=$SECONDS; shift
  until "$@"; do (( SECONDS - t0 < limit )) || return 1; sleep 0.5; done
}

if [[ $RANKS_ONLY -eq 0 ]]; then
# --- a plaintext non-loopback listen is refused ----------------------------------------------------
set +e
in_ns l timeout 20 "$BIN/cotrain-learner" --config "$CONFIG" --listen "$NET.1:$((PORT + 1))" \
  --run-dir "$OUT/refused-run" --steps 1000 >"$OUT/insecure.log" 2>&1
rc=$?
set -e
[[ $rc -ne 0 && $rc -ne 124 ]] || fail "learner listened in plaintext on $NET.1 (exit $rc)"
grep -q -- "--insecure" "$OUT/insecure.log" || fail "the refusal does not name --insecure"
log "plaintext listen on $NET.1 refused (exit $rc)"

# --- the run ---------------------------------------------------------------------------------------
# Background processes are started by `ip netns exec` itself (it execs the binary), never through
# a shell function, so that $! is the binary's pid and the teardown can kill it.
# --debug-train-delay-ms stretches the run (~0.25 s per iteration) so that it outlasts the cut
# and the reconnection whatever the machine's speed.
ip netns exec "${P}-l" "$BIN/cotrain-learner" --config "$CONFIG" --listen "$LADDR" --run-dir "$RUN" \
  --steps "$STEPS" --tls-cert "$CERTS/server.pem" --tls-key "$CERTS/server.key" \
  --token-file "$CERTS/token" --threads 1 --debug-train-delay-ms "$DELAY_MS" >"$OUT/learner.log" 2>&1 &
LPID=$!
PIDS+=("$LPID")
ip netns exec "${P}-a1" "$BIN/cotrain-actor" --learner "$LADDR" --envs "$ENVS" --seed 1000 \
  --name a1 --tls-ca "$CERTS/ca.pem" --token-file "$CERTS/token" --give-up-after 120 \
  >"$OUT/actor-a1.log" 2>&1 &
A1=$!
PIDS+=("$A1")
ip netns exec "${P}-a2" "$BIN/cotrain-actor" --learner "$LADDR" --envs "$ENVS" --seed 2000 \
  --name a2 --tls-ca "$CERTS/ca.pem" --token-file "$CERTS/token" --give-up-after 120 \
  >"$OUT/actor-a2.log" 2>&1 &
A2=$!
PIDS+=("$A2")

steps_done() {  # env steps of the learner's latest metrics row, 0 before the first
  local v=""
  [[ -f "$RUN/metrics.csv" ]] && v=$(tail -n 1 "$RUN/metrics.csv" | awk -F, '$2 ~ /^[0-9]+$/ { print $2 }')
  echo "${v:-0}"
}
wait_steps() {  # target seconds
  local t0=$SECONDS
  while (( $(steps_done) < $1 )); do
    kill -0 "$LPID" 2>/dev/null || fail "learner exited early"
    (( SECONDS - t0 < $2 )) || fail "no progress to $1 env steps within $2 s"
    sleep 0.5
  done
}

# --- a wrong token is refused ----------------------------------------------------------------------
printf "%064d\n" 0 >"$OUT/bad_token"   # well-formed (64 characters), but not the token
chmod 600 "$OUT/bad_token"
set +e
in_ns a2 timeout 60 "$BIN/cotrain-actor" --learner "$LADDR" --envs 2 --seed 9 --name intruder \
  --tls-ca "$CERTS/ca.pem" --token-file "$OUT/bad_token" --give-up-after 20 \
  >"$OUT/intruder.log" 2>&1
rc=$?
set -e
[[ $rc -ne 0 && $rc -ne 124 ]] || fail "an actor with a wrong token was not refused (exit $rc)"
grep -Eqi "unauthenticated|refused our token" "$OUT/intruder.log" || fail "the intruder's log does not say it was refused"
grep -qi "unauthenticated" "$OUT/learner.log" || fail "the learner did not log the refused call"
log "actor with a wrong token refused (exit $rc)"

# --- cut the first actor's link mid-run ------------------------------------------------------------
wait_steps $((STEPS / 10)) 300
before=$(steps_done)
log "cutting a1's link at $before env steps for $CUT s"
ip link set "${P}a1" down
sleep "$CUT"
during=$(steps_done)
# The learner noticed the dead connection by its keepalive while the link was still down.
grep -q "actor session 'actor-.*' ended before the stop (cancelled or broken)" "$OUT/learner.log" \
  || fail "the learner did not mark a1's session lost within the $CUT s cut"
ip link set "${P}a1" up
a1_up_restored=$(cat "/sys/class/net/${P}a1/statistics/rx_bytes")
log "link restored at $during env steps"
(( during > before )) || fail "training stopped while a1 was cut off ($before -> $during)"

wait "$LPID" && lrc=0 || lrc=$?
wait "$A1" && a1rc=0 || a1rc=$?
wait "$A2" && a2rc=0 || a2rc=$?
PIDS=()
log "exit codes: learner $lrc, a1 $a1rc, a2 $a2rc"
[[ $lrc -eq 0 ]] || fail "learner exited $lrc"
[[ $a1rc -eq 0 ]] || fail "actor a1 exited $a1rc"
[[ $a2rc -eq 0 ]] || fail "actor a2 exited $a2rc"
[[ -s "$RUN/export/observer.pt" && -s "$RUN/export/target.pt" ]] || fail "no export in $RUN/export"

# a1 must have reconnected: the cut outlasts the actor's keepalive (ping every 5 s, 5 s timeout),
# so its stream broke and it opened a second session; and it sent data after the link came back.
a1_sessions=$(sed -n 's/.*weight updates, \([0-9]*\) sessions.*/\1/p' "$OUT/actor-a1.log" | tail -n 1)
[[ -n "$a1_sessions" ]] || fail "no summary line in actor-a1.log"
(( a1_sessions >= 2 )) || fail "a1 did not reconnect after the cut ($a1_sessions session)"
a1_up_end=$(cat "/sys/class/net/${P}a1/statistics/rx_bytes")
(( a1_up_end - a1_up_restored > 100000 )) \
  || fail "a1 sent only $((a1_up_end - a1_up_restored)) bytes after the link came back"
final=$(steps_done)
(( final >= STEPS )) || fail "final env steps $final below the budget $STEPS"
lost=$(/usr/bin/python3 -c 'import csv,sys; r=list(csv.DictReader(open(sys.argv[1]))); print(int(float(r[-1]["sessions_lost"])))' "$RUN/metrics.csv")
(( lost >= 1 )) || fail "metrics.csv does not count the lost session (sessions_lost $lost)"
log "the cut session was marked lost and counted (sessions_lost $lost)"

# --- bytes on the wire ------------------------------------------------------------------------------
stats() { cat "/sys/class/net/${P}$1/statistics/$2_bytes"; }
# Root-side veth ends: rx = bytes the host sent (actor -> learner), tx = bytes it received.
a1_up=$(stats a1 rx) a1_down=$(stats a1 tx) a2_up=$(stats a2 rx) a2_down=$(stats a2 tx)
sent() { sed -n 's/.* fragments, \([0-9]*\) env steps sent, \([0-9]*\) weight updates.*/\1 \2/p' "$1" | tail -n 1; }
read -r a1_steps a1_updates <<<"$(sent "$OUT/actor-a1.log")"
read -r a2_steps a2_updates <<<"$(sent "$OUT/actor-a2.log")"
[[ -n "$a1_steps" && -n "$a2_steps" ]] || fail "no 'env steps sent' summary in the actor logs"
/usr/bin/python3 - "$a1_up" "$a1_down" "$a1_steps" "$a1_updates" "$a2_up" "$a2_down" "$a2_steps" \
  "$a2_updates" "$ENVS" <<'EOF' | tee "$OUT/bytes.md"
import sys
v = [int(x) for x in sys.argv[1:]]
envs = v[8]
print("| actor | env steps sent | weight updates | up bytes / env step | down bytes / weight update |")
print("|---|---|---|---|---|")
for name, (up, down, steps, upd) in (("a1", v[0:4]), ("a2", v[4:8])):
    print(f"| {name} ({envs} envs) | {steps} | {upd} | {up / max(steps, 1):.1f} | {down / max(upd, 1):.0f} |")
EOF
log "a1: $a1_sessions session(s); final $final env steps"
grep -q "learner done" "$OUT/learner.log" || fail "the learner's log has no final summary"

# --- the learner's link cut: the actors retry, and give up only after --give-up-after ----------------
RUN2="$OUT/run2"
# Only the connections matter here: a slow learner (1 s per iteration) keeps its CPU for the
# tests that run beside this one.
GIVE_UP=30
CUT2=20                  # < GIVE_UP, > the actors' keepalive (5 s ping + 5 s timeout)
ip netns exec "${P}-l" "$BIN/cotrain-learner" --config "$CONFIG" --listen "$LADDR" --run-dir "$RUN2" \
  --steps 100000000 --tls-cert "$CERTS/server.pem" --tls-key "$CERTS/server.key" \
  --token-file "$CERTS/token" --threads 1 --debug-train-delay-ms 1000 >"$OUT/learner2.log" 2>&1 &
L2=$!
PIDS+=("$L2")
for h in a1 a2; do
  ip netns exec "${P}-$h" "$BIN/cotrain-actor" --learner "$LADDR" --envs "$ENVS" --seed 3000 \
    --name "b-$h" --tls-ca "$CERTS/ca.pem" --token-file "$CERTS/token" --give-up-after "$GIVE_UP" \
    >"$OUT/actor2-$h.log" 2>&1 &
  PIDS+=("$!")
done
B1=${PIDS[-2]} B2=${PIDS[-1]}
registered() { grep -c "registered as" "$1" 2>/dev/null || true; }
both_registered() { (( $(registered "$OUT/actor2-a1.log") >= $1 && $(registered "$OUT/actor2-a2.log") >= $1 )); }
wait_for 120 both_registered 1 || fail "the second run's actors did not register"
log "cutting the learner's link for $CUT2 s (actors give up after $GIVE_UP s)"
ip link set "${P}l" down
sleep "$CUT2"
kill -0 "$B1" 2>/dev/null && kill -0 "$B2" 2>/dev/null \
  || fail "an actor gave up during a $CUT2 s cut, before --give-up-after $GIVE_UP"
ip link set "${P}l" up
wait_for 120 both_registered 2 || fail "the actors did not reconnect after the learner's link came back"
log "both actors reconnected after the learner's link came back"
ip link set "${P}l" down
t0=$SECONDS
wait "$B1" && b1rc=0 || b1rc=$?
wait "$B2" && b2rc=0 || b2rc=$?
waited=$((SECONDS - t0))
log "with the learner gone for good the actors exited $b1rc and $b2rc after $waited s"
[[ $b1rc -eq 3 && $b2rc -eq 3 ]] || fail "the actors did not give up with exit 3 ($b1rc, $b2rc)"
(( waited >= GIVE_UP )) || fail "the actors gave up after $waited s, before --give-up-after $GIVE_UP"
ip link set "${P}l" up
kill -TERM "$L2"
wait "$L2" && l2rc=0 || l2rc=$?
PIDS=()
[[ $l2rc -eq 0 ]] || fail "the second learner exited $l2rc on SIGTERM"
fi  # RANKS_ONLY

# --- learner ranks: two ranks, one killed, the group stops, --resume finishes -----------------------
RUN3="$OUT/run3"
rm -rf "$RUN3" "$OUT"/rank[01].log "$OUT"/ranks-actor-*.log
R0="$NET.1:$((PORT + 10))" R1="$NET.4:$((PORT + 10))" RDV="$NET.1:$((PORT + 11))"
M0="$NET.1:9100" M1="$NET.4:9100"
RANK_STEPS=400000         # 8,192 env steps per iteration on 2 ranks: ~49 iterations
start_rank() {  # rank, namespace, listen address, metrics address, log, extra flags...
  local r=$1 ns=$2 addr=$3 maddr=$4 logf=$5; shift 5
  local dir="$RUN3"; [[ $r -eq 0 ]] || dir="$RUN3/rank-$r"
  ip netns exec "${P}-$ns" "$BIN/cotrain-learner" --config "$CONFIG" --listen "$addr" --run-dir "$dir" \
    --steps "$RANK_STEPS" --tls-cert "$CERTS/server.pem" --tls-key "$CERTS/server.key" \
    --token-file "$CERTS/token" --world-size 2 --rank "$r" --rendezvous "$RDV" \
    --group-host "${addr%:*}" --group-timeout 20 --threads 1 --metrics-addr "$maddr" \
    --debug-train-delay-ms 100 "$@" >>"$OUT/$logf" 2>&1 &
  PIDS+=("$!")
}
start_ranks_actor() {  # host, home rank, last byte of the host's address, log
  ip netns exec "${P}-$1" "$BIN/cotrain-actor" --learner "$R0,$R1" --learner-start "$2" \
    --envs "$ENVS" --seed "$((4000 + $2))" --name "r-$1" --tls-ca "$CERTS/ca.pem" \
    --token-file "$CERTS/token" --give-up-after 120 --failover-after 60 --metrics-addr "$NET.${3}:9101" \
    >>"$OUT/$4" 2>&1 &
  PIDS+=("$!")
}
# Scraped from actor host a1 (the root namespace has no address on the bridge).
scrape() { in_ns a1 /usr/bin/python3 -c 'import sys, urllib.request
print(urllib.request.urlopen("http://" + sys.argv[1] + "/metrics", timeout=5).read().decode())' "$1" 2>/dev/null; }
metric() { scrape "$1" | awk -v n="$2" '$1 == n { print $2 }'; }
alive() { [[ -e "/proc/$1/stat" ]] && ! grep -q '^[0-9]* (.*) Z' "/proc/$1/stat" 2>/dev/null; }
rows3() { [[ -f "$RUN3/metrics.csv" ]] && echo $(( $(wc -l <"$RUN3/metrics.csv") - 1 )) || echo 0; }

start_rank 0 l "$R0" "$M0" rank0.log
K0=${PIDS[-1]}
start_rank 1 l2 "$R1" "$M1" rank1.log
K1=${PIDS[-1]}
start_ranks_actor a1 0 2 ranks-actor-a1.log
C1=${PIDS[-1]}
start_ranks_actor a2 1 3 ranks-actor-a2.log
C2=${PIDS[-1]}
rows_at_least() { (( $(rows3) >= $1 )); }
wait_for 120 rows_at_least 5 || fail "the two ranks did not train 5 iterations (see rank0.log, rank1.log)"
scrape "$M1" | grep '^cotrain_learner_info{.*world_size="2"' >/dev/null || fail "rank 1's metrics do not say world size 2"
it1=$(metric "$M1" cotrain_learner_iterations_total)
[[ -n "$it1" ]] && (( ${it1%.*} >= 1 )) || fail "rank 1's metrics show no iteration ($it1)"
sent=$(metric "$NET.3:9101" cotrain_actor_env_steps_sent_total)
[[ -n "$sent" ]] && (( ${sent%.*} > 0 )) || fail "actor a2's metrics show no env steps sent ($sent)"
log "2 ranks training ($(rows3) iterations); metrics scraped from rank 1 ($it1 iterations) and actor a2"
kill -KILL "$K1"
wait "$K1" 2>/dev/null || true
t0=$SECONDS
wait "$K0" && k0rc=0 || k0rc=$?
log "rank 1 killed: rank 0 exited $k0rc after $((SECONDS - t0)) s"
[[ $k0rc -eq 1 ]] || fail "rank 0 exited $k0rc after rank 1 was killed (expected 1)"
(( SECONDS - t0 <= 25 )) || fail "rank 0 took $((SECONDS - t0)) s to notice (group timeout 20 s)"
grep -q "rank 1 has exited, crashed or not answered" "$OUT/rank0.log" || fail "rank 0's error does not name rank 1"
grep -q -- "--resume" "$OUT/rank0.log" || fail "rank 0's error does not say to resume"
before=$(rows3)
alive "$C2" || fail "actor a2 (home: the killed rank) gave up instead of retrying"
log "restarting both ranks with --resume at $before iterations"
start_rank 0 l "$R0" "$M0" rank0.log --resume
K0=${PIDS[-1]}
start_rank 1 l2 "$R1" "$M1" rank1.log --resume
K1=${PIDS[-1]}
# a1 was told to stop by rank 0 as it stopped (a Deployment would restart it): start it again.
kill -TERM "$C1" 2>/dev/null || true
wait "$C1" || true
start_ranks_actor a1 0 2 ranks-actor-a1.log
C1=${PIDS[-1]}
wait "$K0" && k0rc=0 || k0rc=$?
wait "$K1" && k1rc=0 || k1rc=$?
wait "$C1" && c1rc=0 || c1rc=$?
wait "$C2" && c2rc=0 || c2rc=$?
PIDS=()
log "after --resume: ranks exited $k0rc and $k1rc, actors $c1rc and $c2rc"
[[ $k0rc -eq 0 && $k1rc -eq 0 ]] || fail "the resumed ranks exited $k0rc and $k1rc"
[[ $c1rc -eq 0 && $c2rc -eq 0 ]] || fail "the ranks' actors exited $c1rc and $c2rc"
grep -q "resumed from" "$OUT/rank0.log" || fail "rank 0 did not resume from its checkpoint"
[[ -s "$RUN3/export/observer.pt" && -s "$RUN3/export/target.pt" ]] || fail "no export in $RUN3/export"
final3=$(tail -n 1 "$RUN3/metrics.csv" | awk -F, '{ print $2 }')
(( final3 >= RANK_STEPS )) || fail "the ranks' run ended at $final3 env steps, below $RANK_STEPS"
[[ ! -e "$RUN3/rank-1/metrics.csv" ]] || fail "rank 1 wrote a metrics.csv of its own"
log "learner ranks: rank 1 killed, rank 0 stopped naming it, --resume finished at $final3 env steps"
log "PASS ($OUT)"
