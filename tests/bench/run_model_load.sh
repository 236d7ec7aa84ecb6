#!/usr/bin/env bash
# Model load time and bytes per triangle (issue "Bring your own scene"):
# the largest glTF of Debian's assimp-testmodels (2CylinderEngine.glb), an
# OBJ with its MTL and treeray's own glTF, each against the same placed
# triangles written as binary PLY, loaded alternately, medians of ROUNDS.
# Writes results/model_load.csv.
# Usage: tests/bench/run_model_load.sh [BUILD_DIR] [ROUNDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
rounds="${2:-7}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
models=/usr/share/assimp/models
csv="$here/results/model_load.csv"
rm -f "$csv"
for m in "$models/glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb" \
         "$models/OBJ/spider.obj" \
         "$root/scenes/meshes/shelf.gltf"; do
  [ -f "$m" ] || { echo "skipped (not installed): $m" >&2; continue; }
  "$build/bin/treeray_bench" model-load "$m" "$work/same.ply" "$csv" --repeat "$rounds"
done
echo "wrote $csv"
