#!/usr/bin/env bash
# What two of the node intersector's Embree settings cost Embree itself:
# the raw tracer (tests/bench/raw_frame.h) renders each frame as it is, with
# RTC_SCENE_FLAG_COMPACT, and with COMPACT plus a filter function that
# accepts every hit, each against treeray's embedded N = 1 in the same
# process (treeray_bench frame-raw: alternating, medians of 3). The rest of
# the gap to raw Embree is in treeray's own code. Writes
# results/embree_settings.csv (frame-raw's columns, raw_compact and
# raw_filter last).
# Usage: MESH=path/to/displaced-1m.json tests/bench/run_embree_settings.sh [BUILD_DIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
source "$here/bench_mesh.sh"
mesh="$(bench_mesh "$work")"
out="$here/results/embree_settings.csv"
rm -f "$out"
run() {  # SCENE W H
  for s in "0 0" "1 0" "1 1"; do
    set -- "$1" "$2" "$3" $s
    "$build/bin/treeray_bench" frame-raw "$1" "$out" --threads 2 --width "$2" --height "$3" \
      --raw_compact "$4" --raw_filter "$5"
  done
}
run "$mesh" 1024 1024
run "$root/scenes/bunny.json" 1280 960
run "$root/scenes/spheres.json" 1280 960
echo "wrote $out"
