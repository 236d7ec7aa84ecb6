#!/usr/bin/env bash
# Embedded cluster: the same scene rendered over N = 1, 3, 7, 15 slots in
# one process, both recursion modes, all in one run; writes
# results/cluster.csv (wall time, Mrays/s, node visits and hops per ray,
# peak waiting rays) and the ratios against N = 1.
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
echo "scene,nodes,mode,wall_s,trace_s,mrays_s,visits_per_ray,hops_per_ray,bytes_per_forwarded_ray,peak_waiting,throughput_vs_n1" > "$out/cluster.csv"
for scene in "$root/scenes/bunny.json" "$root/scenes/spheres.json" "$big"; do
  for mode in accumulate return; do
    base=""
    for n in 1 3 7 15; do
      "$build/bin/treeray" render "$scene" -o "$out/cluster.png" --nodes $n --mode $mode --stats "$out/cluster_stats.json" > /dev/null
      python3 - "$scene" $n $mode "$out/cluster_stats.json" "$base" >> "$out/cluster.csv" <<'PY'
import json, os, sys
scene, n, mode, path, base = sys.argv[1:]
j = json.load(open(path))
m = j["mrays_per_second"]
ratio = m / float(base) if base else 1.0
print(f"{os.path.basename(scene)},{n},{mode},{j['seconds']['wall']:.3f},{j['seconds']['trace']:.3f},{m:.3f},"
      f"{j['node_visits_per_ray']:.3f},{j['hops_per_ray']:.3f},{j['bytes_per_forwarded_ray']:.1f},{j['peak_waiting']},{ratio:.3f}")
PY
      [ -n "$base" ] || base=$(tail -1 "$out/cluster.csv" | cut -d, -f6)
    done
  done
done
rm -f "$out/cluster.png" "$out/cluster_stats.json"
column -s, -t "$out/cluster.csv"
