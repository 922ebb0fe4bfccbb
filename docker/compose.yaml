# One learner and N actors on one Docker host:
#   docker compose -f docker/compose.yaml build
#   docker compose -f docker/compose.yaml up -d --scale actor=N
# The token and TLS files are compose secrets read from docker/k8s/secrets/ (the same files the
# Kubernetes kustomization uses; see docker/k8s/secrets/README.md); they appear in the containers as
# /run/secrets/<name>. The run directory (checkpoints, metrics.csv, export/) is the named volume
# `run`; a restarted learner finds its checkpoints there and resumes (learner-entrypoint.sh).
# Two learner ranks (docs/cluster.md, "Learner ranks"):
#   COTRAIN_LEARNERS=2 docker compose -f docker/compose.yaml --profile ranks up -d --scale actor=N
# starts `learner-1` as rank 1 beside `learner` (rank 0, which alone keeps the run); every actor
# then knows both ranks. Each learner rank serves Prometheus metrics on port 9100.
name: cotrain

x-cotrain-image: &image
  image: ${COTRAIN_IMAGE:-cotrain:latest}

x-hardening: &hardening
  user: "10001:10001"
  read_only: true
  tmpfs:
    - /tmp
  cap_drop:
    - ALL
  security_opt:
    - no-new-privileges:true
  init: true

services:
  learner:
    <<: [*image, *hardening]
    hostname: cotrain-learner-0   # rank 0 (learner-entrypoint.sh reads the rank from the name)
    build:
      context: ..
      dockerfile: docker/Dockerfile
    entrypoint: ["/usr/local/bin/learner-entrypoint.sh"]
    command: &learner-command
      - --config
      - /etc/cotrain/config/cotrain.yaml
      - --listen
      - 0.0.0.0:50051
      - --run-dir
      - /var/lib/cotrain/run
      # TLS and the shared token (docs/service.md, "Security").
      - --tls-cert
      - /run/secrets/cotrain-tls-cert
      - --tls-key
      - /run/secrets/cotrain-tls-key
      - --token-file
      - /run/secrets/cotrain-token
      # Prometheus metrics (plaintext HTTP, read-only figures of the run).
      - --metrics-addr
      - 0.0.0.0:9100
    environment:
      COTRAIN_WORLD_SIZE: ${COTRAIN_LEARNERS:-1}
    configs:
      - source: cotrain-config
        target: /etc/cotrain/config/cotrain.yaml
    secrets:
      - cotrain-token
      - cotrain-tls-cert
      - cotrain-tls-key
    volumes:
      - run:/var/lib/cotrain/run
    networks:
      default:
        aliases:
          - cotrain-learner   # the name in the certificate, the same as the Kubernetes Service
          - cotrain-learner-0.cotrain-learner-headless  # rank 0's name, as on Kubernetes
    ports:
      - "50051:50051"       # for actors on other hosts; remove to keep the learner internal
    restart: unless-stopped
    stop_grace_period: 120s # SIGTERM makes the learner checkpoint before it exits
    deploy:
      resources:
        reservations:
          cpus: "2"
          memory: 2g
        limits:
          cpus: "4"
          memory: 6g

  # Rank 1 of two learner ranks (--profile ranks, with COTRAIN_LEARNERS=2). It keeps no files of
  # the run (rank 0 does) and takes rank 0's state at every start.
  learner-1:
    <<: [*image, *hardening]
    profiles: ["ranks"]
    hostname: cotrain-learner-1
    entrypoint: ["/usr/local/bin/learner-entrypoint.sh"]
    command: *learner-command
    environment:
      COTRAIN_WORLD_SIZE: ${COTRAIN_LEARNERS:-2}
    configs:
      - source: cotrain-config
        target: /etc/cotrain/config/cotrain.yaml
    secrets:
      - cotrain-token
      - cotrain-tls-cert
      - cotrain-tls-key
    volumes:
      - run-1:/var/lib/cotrain/run
    networks:
      default:
        aliases:
          - cotrain-learner-1.cotrain-learner-headless
    restart: unless-stopped
    stop_grace_period: 120s
    deploy:
      resources:
        reservations:
          cpus: "2"
          memory: 2g
        limits:
          cpus: "4"
          memory: 6g

  actor:
    <<: [*image, *hardening]
    entrypoint: ["/usr/local/bin/actor-entrypoint.sh"]
    # No --seed: actor-entrypoint.sh derives it from the container's hostname, so every replica of
    # `--scale actor=N` samples different episodes.
    # The learner (COTRAIN_LEARNER); with COTRAIN_LEARNERS=N > 1 the entrypoint lists
    # cotrain-learner-R.cotrain-learner-headless:50051 for every rank R instead.
    environment:
      COTRAIN_LEARNER: cotrain-learner:50051
      COTRAIN_LEARNER_RANKS: ${COTRAIN_LEARNERS:-1}
    command:
      - --envs
      - "8"
      - --threads
      - "1"
      # TLS and the shared token (docs/service.md, "Security").
      - --tls-ca
      - /run/secrets/cotrain-ca
      - --token-file
      - /run/secrets/cotrain-token
    secrets:
      - cotrain-token
      - cotrain-ca
    depends_on:
      - learner
    restart: unless-stopped
    stop_grace_period: 30s
    deploy:
      replicas: 2           # default N; `--scale actor=N` overrides it
      resources:
        reservations:
          cpus: "1"
          memory: 512m
        limits:
          cpus: "1"
          memory: 1g

configs:
  cotrain-config:
    file: ../configs/default.yaml

secrets:
  # Compose bind-mounts these files with their host permissions: make them readable by uid 10001.
  cotrain-token:
    file: ./k8s/secrets/token
  cotrain-tls-cert:
    file: ./k8s/secrets/tls.crt
  cotrain-tls-key:
    file: ./k8s/secrets/tls.key
  cotrain-ca:
    file: ./k8s/secrets/ca.crt

volumes:
  run: {}
  run-1: {}
