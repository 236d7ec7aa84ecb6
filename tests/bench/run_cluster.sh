#!/usr/bin/env bash
# The cluster: bunny, spheres and generated spheres (200k by default)
# rendered at spp 4 over N = 1, 3, 7, 15, 63, 255 slots in one process
# (embedded) and on 7- and 15-daemon clusters on 127.0.0.1 (a coordinator
# and treeray-node processes each), both recursion modes, in one run,
# alternating layouts, three rounds; writes results/cluster_runs.csv (every
# run) and results/cluster.csv (medians): Mrays/s, node visits and hops per
# ray, bytes per forwarded ray, packets per ray, CPU per ray and per hop,
# peak inbox depth, peak bytes queued on a node's streams, peak waiting
# rays, throughput against embedded N = 1 of the same round, and what one
# slot per machine would do: the slots' own thread CPU per ray, the root's
# share of it, modelled_speedup (the slots' CPU over the busiest slot's)
# and cpu_overhead (slot CPU per ray over embedded N = 1's, same round).
# Usage: tests/bench/run_cluster.sh [BUILD_DIR] [SPHERES_COUNT] [ROUNDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
count="${2:-200000}"
rounds="${3:-3}"
layouts="${LAYOUTS:-1 3 7 15 63 255}"  # embedded N
# MESH=path/to/scene.json adds a fourth scene (the 1M displaced mesh, say).
out="$here/results"
mkdir -p "$out"
big="$out/spheres_$count.json"
[ -f "$big" ] || python3 "$root/scenes/gen_spheres.py" --count "$count" --seed 1 -o "$big"

logs="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; rm -rf "$logs"; }
trap cleanup EXIT
await() {  # FILE PATTERN: the line, within 20 s
  for _ in $(seq 200); do grep -m1 "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  echo "no '$2' in $1" >&2; cat "$1" >&2; return 1
}
declare -A coord
for size in 7 15; do  # a coordinator and its daemons, each with its log in $logs
  "$build/bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes $size 2> "$logs/coordinator$size.log" & pids+=($!)
  coord[$size]=$(await "$logs/coordinator$size.log" "ready on" | sed -E 's/.*ready on ([0-9.:]+),.*/\1/')
  for k in $(seq $size); do
    "$build/bin/treeray-node" --listen 127.0.0.1:0 --coordinator "${coord[$size]}" --slot $k 2> "$logs/node$size-$k.log" & pids+=($!)
  done
  for k in $(seq $size); do await "$logs/node$size-$k.log" "ready at" > /dev/null; done
done

runs="$out/cluster_runs.csv"
echo "round,scene,layout,nodes,mode,wall_s,trace_s,mrays_s,visits_per_ray,hops_per_ray,bytes_per_forwarded_ray,packets_per_ray,cpu_us_per_ray,peak_inbox,peak_queued_kb,peak_waiting,slot_cpu_us_per_ray,root_cpu_share,modelled_speedup" > "$runs"
row() {  # ROUND SCENE LAYOUT N MODE STATS
  python3 - "$@" >> "$runs" <<'PY'
import json, os, sys
rnd, scene, layout, n, mode, path = sys.argv[1:]
j = json.load(open(path))
rays = max(1, j["rays"]["total"])
packets = (j["forwarded_rays"] + j["return_packets_sent"]) / rays
print(f"{rnd},{os.path.basename(scene)},{layout},{n},{mode},{j['seconds']['wall']:.3f},{j['seconds']['trace']:.3f},"
      f"{j['mrays_per_second']:.3f},{j['node_visits_per_ray']:.3f},{j['hops_per_ray']:.3f},"
      f"{j['bytes_per_forwarded_ray']:.1f},{packets:.3f},{j['cpu_us_per_ray']:.3f},{j['peak_inbox_packets']},"
      f"{j['peak_queued_bytes'] / 1024:.0f},{j['peak_waiting']},{j['slot_cpu_us_per_ray']:.3f},"
      f"{j['slots'][0]['cpu_share']:.3f},{j['modelled_speedup']:.3f}")
PY
}
stats="$logs/stats.json"
for rnd in $(seq "$rounds"); do
  for scene in "$root/scenes/bunny.json" "$root/scenes/spheres.json" "$big" ${MESH:+"$MESH"}; do
    for mode in accumulate return; do
      for n in $layouts; do
        "$build/bin/treeray" render "$scene" -o "$logs/image.pfm" --spp 4 --nodes $n --mode $mode --stats "$stats" > /dev/null
        row "$rnd" "$scene" embedded $n $mode "$stats"
        # The same without ancestors' copies and with the camera's slot
        # issuing every primary: what those two save, in the same round.
        if [ "$n" -gt 1 ]; then
          "$build/bin/treeray" render "$scene" -o "$logs/plain.pfm" --spp 4 --nodes $n --mode $mode --stats "$stats" \
            --copies=false --spread_primaries=false > /dev/null
          cmp -s "$logs/image.pfm" "$logs/plain.pfm" || { echo "images differ: $scene N=$n $mode" >&2; exit 1; }
          row "$rnd" "$scene" embedded_plain $n $mode "$stats"
        fi
      done
      for size in 7 15; do
        "$build/bin/treeray" render "$scene" -o "$logs/image.pfm" --spp 4 --coordinator "${coord[$size]}" --mode $mode --stats "$stats" > /dev/null
        row "$rnd" "$scene" daemons $size $mode "$stats"
      done
    done
  done
done

# Medians over the rounds; ratios against embedded N = 1 of the same round
# (then their median), CPU per hop against the same round's N = 1.
python3 - "$runs" "$out/cluster.csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
base = {(r["round"], r["scene"], r["mode"]): r for r in rows if r["layout"] == "embedded" and r["nodes"] == "1"}
groups = {}
for r in rows:
    b = base[(r["round"], r["scene"], r["mode"])]
    r["throughput_vs_n1"] = float(r["mrays_s"]) / float(b["mrays_s"])
    hops = float(r["hops_per_ray"])
    r["cpu_us_per_hop"] = (float(r["cpu_us_per_ray"]) - float(b["cpu_us_per_ray"])) / hops if hops > 0 else 0.0
    r["cpu_overhead"] = float(r["slot_cpu_us_per_ray"]) / float(b["slot_cpu_us_per_ray"])
    groups.setdefault((r["scene"], r["layout"], int(r["nodes"]), r["mode"]), []).append(r)
cols = ["wall_s", "trace_s", "mrays_s", "visits_per_ray", "hops_per_ray", "bytes_per_forwarded_ray", "packets_per_ray",
        "cpu_us_per_ray", "cpu_us_per_hop", "peak_inbox", "peak_queued_kb", "peak_waiting", "throughput_vs_n1",
        "slot_cpu_us_per_ray", "root_cpu_share", "modelled_speedup", "cpu_overhead"]
with open(sys.argv[2], "w") as f:
    w = csv.writer(f)
    w.writerow(["scene", "layout", "nodes", "mode"] + cols + ["rounds"])
    for (scene, layout, n, mode), rs in groups.items():
        med = [statistics.median(float(r[c]) for r in rs) for c in cols]
        w.writerow([scene, layout, n, mode] + [f"{v:.3f}" if abs(v) < 1000 else f"{v:.0f}" for v in med] + [len(rs)])
PY
column -s, -t "$out/cluster.csv"
