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
set -eu

name=${COTRAIN_ACTOR_NAME:-${POD_NAME:-$(uname -n)}}
has_learner=0; has_seed=0; has_name=0
for a in "$@"; do
  case "$a" in
    --learner|--learner=*) has_learner=1 ;;
    --seed|--seed=*) has_seed=1 ;;
    --name|--name=*) has_name=1 ;;
  esac
done
[ "$has_learner" = 1 ] || set -- "$@" --learner "${COTRAIN_LEARNER:-cotrain-learner:50051}"
if [ "$has_seed" = 0 ]; then
  seed=$(printf '%s/%s' "${COTRAIN_SEED_BASE:-0}" "$name" | cksum | cut -d' ' -f1)
  set -- "$@" --seed "$seed"
fi
[ "$has_name" = 1 ] || set -- "$@" --name "$name"
echo "actor-entrypoint: cotrain-actor $*" >&2
exec cotrain-actor "$@"
