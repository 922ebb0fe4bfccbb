#!/bin/sh
# Container entrypoint of an actor: runs `cotrain-actor ARGS...` with a seed of its own.
#
#   actor-entrypoint.sh [cotrain-actor flags...]
# With no --learner flag, --learner $COTRAIN_LEARNER (default cotrain-learner:50051) is added.
# With no --seed flag, the seed is derived from this replica's name (POD_NAME from the Kubernetes
# downward API, else the hostname: a Deployment pod name or a compose container id), so replicas
# of one Deployment / `compose --scale` sample different episodes:
#   seed = CRC-32 (cksum) of "$COTRAIN_SEED_BASE/$name"
# With no --name flag, --name $name is added so the learner's logs name the pod.
# Learner ranks (docs/cluster.md): COTRAIN_LEARNER may list every rank's address, comma-separated;
# or COTRAIN_LEARNER_RANKS=N > 1 makes the list cotrain-learner-0..N-1.cotrain-learner-headless:PORT
# (COTRAIN_LEARNER_STATEFULSET, COTRAIN_LEARNER_HEADLESS, COTRAIN_LEARNER_PORT: cotrain-learner,
# cotrain-learner-headless, 50051), with --tls-server-name cotrain-learner (the certificate's name)
# when --tls-ca is given. The actor's home rank is then picked from a hash of its --name.
set -eu

name=${COTRAIN_ACTOR_NAME:-${POD_NAME:-$(uname -n)}}
has_learner=0; has_seed=0; has_name=0; has_ca=0; has_server_name=0
for a in "$@"; do
  case "$a" in
    --tls-ca|--tls-ca=*) has_ca=1 ;;
    --tls-server-name|--tls-server-name=*) has_server_name=1 ;;
    --learner|--learner=*) has_learner=1 ;;
    --seed|--seed=*) has_seed=1 ;;
    --name|--name=*) has_name=1 ;;
  esac
done
ranks=${COTRAIN_LEARNER_RANKS:-1}
case "$ranks" in ''|*[!0-9]*) echo "actor-entrypoint: COTRAIN_LEARNER_RANKS '$ranks' is not a positive integer" >&2; exit 2 ;; esac
if [ "$has_learner" = 0 ] && [ "$ranks" -gt 1 ]; then
  list=""
  r=0
  while [ "$r" -lt "$ranks" ]; do
    list="${list:+$list,}${COTRAIN_LEARNER_STATEFULSET:-cotrain-learner}-$r.${COTRAIN_LEARNER_HEADLESS:-cotrain-learner-headless}:${COTRAIN_LEARNER_PORT:-50051}"
    r=$((r + 1))
  done
  set -- "$@" --learner "$list"
  if [ "$has_ca" = 1 ] && [ "$has_server_name" = 0 ]; then
    set -- "$@" --tls-server-name "${COTRAIN_TLS_SERVER_NAME:-cotrain-learner}"
  fi
fi
[ "$has_learner" = 1 ] || [ "$ranks" -gt 1 ] || set -- "$@" --learner "${COTRAIN_LEARNER:-cotrain-learner:50051}"
if [ "$has_seed" = 0 ]; then
  seed=$(printf '%s/%s' "${COTRAIN_SEED_BASE:-0}" "$name" | cksum | cut -d' ' -f1)
  set -- "$@" --seed "$seed"
fi
[ "$has_name" = 1 ] || set -- "$@" --name "$name"
echo "actor-entrypoint: cotrain-actor $*" >&2
exec cotrain-actor "$@"
