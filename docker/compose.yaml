# One learner and N actors on one Docker host:
#   docker compose -f docker/compose.yaml build
#   docker compose -f docker/compose.yaml up -d --scale actor=N
# The token and TLS files are compose secrets read from docker/k8s/secrets/ (the same files the
# Kubernetes kustomization uses; see docker/k8s/secrets/README.md); they appear in the containers as
# /run/secrets/<name>. The run directory (checkpoints, metrics.csv, export/) is the named volume
# `run`; a restarted learner finds its checkpoints there and resumes (learner-entrypoint.sh).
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
    build:
      context: ..
      dockerfile: docker/Dockerfile
    entrypoint: ["/usr/local/bin/learner-entrypoint.sh"]
    command:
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

  actor:
    <<: [*image, *hardening]
    entrypoint: ["/usr/local/bin/actor-entrypoint.sh"]
    # No --seed: actor-entrypoint.sh derives it from the container's hostname, so every replica of
    # `--scale actor=N` samples different episodes.
    command:
      - --learner
      - cotrain-learner:50051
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
