#!/usr/bin/env bash
# Installs every Debian 12 package that treeray's build, tests and benchmarks
# need. Idempotent and non-interactive; run as root on a bare machine.
#   deploy/install-deps.sh            everything (the README's commands, CI)
#   deploy/install-deps.sh daemons    only what building the three binaries
#                                     without tests or OpenImageIO needs
#                                     (deploy/Dockerfile's build stage)
set -euo pipefail

daemon_packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config ca-certificates
  # wire format and RPC
  protobuf-compiler libprotobuf-dev libgrpc++-dev protobuf-compiler-grpc
  # core libraries
  libabsl-dev libglm-dev libembree-dev libpng-dev
  # scene loading: JSON, PLY (assimp), OBJ and MTL (tinyobjloader), glTF (tinygltf)
  nlohmann-json3-dev libassimp-dev libtinyobjloader-dev libtinygltf-dev
  # HTTP: /metrics and the coordinator's web view
  libcivetweb-dev
)
packages=(
  "${daemon_packages[@]}" git
  # image formats beyond PNG and PFM, image reading (libtreeray_image_io.so)
  libopenimageio-dev openimageio-tools
  # tests; fuzzing (tests/fuzz: clang with libFuzzer and the sanitizers)
  libgtest-dev libgmock-dev clang-14 libclang-rt-14-dev
  # real glTF 2.0 and OBJ files, valid and broken, for the model tests
  assimp-testmodels
  # the format check (.ci/format.sh)
  clang-format-14
  # benchmarks and reports
  povray gnuplot-nox python3
  # deployment checks (compose validation, manifest parsing, namespaces)
  iproute2 python3-yaml docker-compose
  # the web view's test (headless)
  chromium
)
case "${1:-all}" in
  all) ;;
  daemons) packages=("${daemon_packages[@]}") ;;
  *) echo "install-deps: unknown set '$1' (all or daemons)" >&2; exit 2 ;;
esac

export DEBIAN_FRONTEND=noninteractive
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${packages[@]}" >/dev/null
echo "install-deps: ${#packages[@]} packages present"
