# syntax=docker/dockerfile:1
# cotrain container image: cotrain-learner, cotrain-actor, cotrain and configs/ on Debian 12.
# Build from the repository root (the context must be the root, see .dockerignore):
#   docker build -f docker/Dockerfile -t cotrain:latest .
#
# Stage 1 builds exactly as ./scripts/test.sh does: scripts/deps.sh installs the same Debian
# packages (its COTRAIN_PACKAGES list), scripts/build.sh configures and builds with the same CMake
# options (Release, build/). scripts/check_manifests.py verifies this file keeps doing both.

FROM debian:12 AS build
ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src
# deps.sh first, alone, so the package layer is cached across source changes.
COPY scripts/deps.sh scripts/deps.sh
RUN ./scripts/deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
ARG COTRAIN_JOBS=2
RUN COTRAIN_JOBS=${COTRAIN_JOBS} ./scripts/build.sh \
 && install -d /out/bin \
 && install -m 0755 build/bin/cotrain-learner build/bin/cotrain-actor build/bin/cotrain /out/bin/

# Stage 2: runtime libraries only (no compilers, no -dev packages, no Python). These are the
# shared-library packages behind the -dev packages of the build set:
#   libtorch-dev -> libtorch1.13 (+ libopenblas0-pthread as its BLAS), libgloo-dev -> libgloo0
#   (the learner ranks' collectives; libtorch1.13 depends on it too), libgrpc++-dev -> libgrpc++1.51,
#   libgrpc29, libabsl20220623, libre2-9, libc-ares2, libssl3, zlib1g; libprotobuf-dev -> libprotobuf32;
#   libspdlog-dev -> libspdlog1.10, libfmt9; libyaml-cpp-dev -> libyaml-cpp0.7.
# Eigen, CLI11, nlohmann-json are header-only; GoogleTest is for tests only.
FROM debian:12-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libtorch1.13 libopenblas0-pthread libgloo0 \
      libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 libre2-9 libc-ares2 libssl3 zlib1g \
      libspdlog1.10 libfmt9 libprometheus-cpp-core1.0 libprometheus-cpp-pull1.0 libyaml-cpp0.7 \
 && rm -rf /var/lib/apt/lists/*
RUN groupadd --system --gid 10001 cotrain \
 && useradd --system --uid 10001 --gid cotrain --home-dir /var/lib/cotrain --shell /usr/sbin/nologin cotrain \
 && install -d -o cotrain -g cotrain -m 0750 /var/lib/cotrain /var/lib/cotrain/run
COPY --from=build /out/bin/cotrain-learner /out/bin/cotrain-actor /out/bin/cotrain /usr/local/bin/
COPY configs/ /opt/cotrain/configs/
COPY docker/learner-entrypoint.sh docker/actor-entrypoint.sh /usr/local/bin/
ENV COTRAIN_RUN_DIR=/var/lib/cotrain/run \
    COTRAIN_CONFIG=/opt/cotrain/configs/default.yaml \
    COTRAIN_LISTEN=0.0.0.0:50051
WORKDIR /var/lib/cotrain
USER 10001:10001
EXPOSE 50051
# Pick the role with the entrypoint: learner-entrypoint.sh (default), actor-entrypoint.sh, or
# plain `cotrain ...` for eval / export / rollout.
ENTRYPOINT ["/usr/local/bin/learner-entrypoint.sh"]
