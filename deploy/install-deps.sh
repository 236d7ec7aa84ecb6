#!/usr/bin/env bash
# Installs every Debian 12 package that treeray's build, tests and benchmarks
# need. Idempotent and non-interactive; run as root on a bare machine.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config git ca-certificates
  # wire format and RPC
  protobuf-compiler libprotobuf-dev libgrpc++-dev protobuf-compiler-grpc
  # core libraries
  libabsl-dev libglm-dev libopenimageio-dev openimageio-tools libembree-dev libpng-dev
  # scene loading: JSON, PLY (assimp), OBJ (tinyobjloader)
  nlohmann-json3-dev libassimp-dev libtinyobjloader-dev
  # tests
  libgtest-dev libgmock-dev
  # benchmarks and reports
  povray gnuplot-nox python3
  # deployment checks (compose validation, manifest parsing, namespaces)
  iproute2 python3-yaml docker-compose
)

export DEBIAN_FRONTEND=noninteractive
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${packages[@]}" >/dev/null
echo "install-deps: ${#packages[@]} packages present"
