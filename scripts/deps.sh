#!/usr/bin/env bash
# Installs the Debian packages cotrain needs, only those that are missing.
# Run by test.sh and train.sh. Needs root (or sudo) when anything is missing.
# Usage: scripts/deps.sh        (prints nothing when every package is there)
set -euo pipefail
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
COTRAIN_PACKAGES=(
  cmake g++ make pkg-config clang clang-format libclang-rt-14-dev openssl iproute2
  libtorch-dev libopenblas0-pthread libgloo-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libspdlog-dev libeigen3-dev libgtest-dev libgmock-dev
  libyaml-cpp-dev libcli11-dev nlohmann-json3-dev
  python3-torch python3-numpy python3-sklearn python3-matplotlib python3-yaml
  prometheus-cpp-dev prometheus
  podman buildah runc debootstrap
)
missing=()
for p in "${COTRAIN_PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "deps: installing missing packages: ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
  $SUDO apt-get update
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
fi
