#!/usr/bin/env bash
# The cluster: the same scene rendered over N = 1, 3, 7, 15 slots in one
# process (embedded) and on a 7-daemon cluster on 127.0.0.1 (a coordinator
# and 7 treeray-node processes), both recursion modes, all in one run;
# writes results/cluster.csv (wall time, Mrays/s, node visits and hops per
# ray, bytes per forwarded ray, packets per ray, peak waiting rays) and the
# ratios against embedded N = 1.
# Usage: tests/bench/run_cluster.sh [BUILD_DIR] [SPHERES_COUNT]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
count="${2:-1000000}"
out="$here/results"
mkdir -p "$out"
big="$out/spheres_$count.json"
[ -f "$big" ] || python3 "$root/scenes/gen_spheres.py" --count "$count" --seed 1 -o "$big"

# The 7-daemon localhost cluster, each daemon with its log in $logs.
logs="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; rm -rf "$logs"; }
trap cleanup EXIT
await() {  # FILE PATTERN: the line, within 20 s
  for _ in $(seq 200); do grep -m1 "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  echo "no '$2' in $1" >&2; cat "$1" >&2; return 1
}
"$build/bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes 7 2> "$logs/coordinator.log" & pids+=($!)
coord=$(await "$logs/coordinator.log" "ready on" | sed -E 's/.*ready on ([0-9.:]+),.*/\1/')
for k in 1 2 3 4 5 6 7; do
  "$build/bin/treeray-node" --listen 127.0.0.1:0 --coordinator "$coord" --slot $k 2> "$logs/node$k.log" & pids+=($!)
done
for k in 1 2 3 4 5 6 7; do await "$logs/node$k.log" "ready at" > /dev/null; done

echo "scene,layout,nodes,mode,wall_s,trace_s,mrays_s,visits_per_ray,hops_per_ray,bytes_per_forwarded_ray,packets_per_ray,peak_waiting,throughput_vs_n1" > "$out/cluster.csv"
row() {  # SCENE LAYOUT N MODE STATS BASE
  python3 - "$@" >> "$out/cluster.csv" <<'PY'
import json, os, sys
scene, layout, n, mode, path, base = sys.argv[1:]
j = json.load(open(path))
m = j["mrays_per_second"]
ratio = m / float(base) if base else 1.0
rays = max(1, j["rays"]["total"])
packets = (j["forwarded_rays"] + j["return_packets_sent"]) / rays
print(f"{os.path.basename(scene)},{layout},{n},{mode},{j['seconds']['wall']:.3f},{j['seconds']['trace']:.3f},{m:.3f},"
      f"{j['node_visits_per_ray']:.3f},{j['hops_per_ray']:.3f},{j['bytes_per_forwarded_ray']:.1f},{packets:.3f},"
      f"{j['peak_waiting']},{ratio:.3f}")
PY
}
for scene in "$root/scenes/bunny.json" "$root/scenes/spheres.json" "$big"; do
  for mode in accumulate return; do
    base=""
    for n in 1 3 7 15; do
      "$build/bin/treeray" render "$scene" -o "$out/cluster.png" --nodes $n --mode $mode --stats "$out/cluster_stats.json" > /dev/null
      row "$scene" embedded $n $mode "$out/cluster_stats.json" "$base"
      [ -n "$base" ] || base=$(tail -1 "$out/cluster.csv" | cut -d, -f7)
    done
    "$build/bin/treeray" render "$scene" -o "$out/cluster.png" --coordinator "$coord" --mode $mode --stats "$out/cluster_stats.json" > /dev/null
    row "$scene" daemons 7 $mode "$out/cluster_stats.json" "$base"
  done
done
rm -f "$out/cluster.png" "$out/cluster_stats.json"
column -s, -t "$out/cluster.csv"
