#!/usr/bin/env bash
# Big scenes over daemons (issue 9): the displaced mesh (default 16.8M
# triangles, 512 x 512) rendered by N treeray-node daemons and a
# treeray-coordinator on 127.0.0.1 from `treeray render --coordinator`,
# and embedded at N = 1 for the reference image. Writes
# results/scale_daemons.csv: wall time from command to image, the
# coordinator's placement and the phase times, peak resident set of the
# CLI, the coordinator and every node (VmHWM), bytes per triangle summed
# over the nodes (over the idle daemons' own) against the embedded
# render's (over its render of one sphere), and the largest difference
# from the embedded image.
# Usage: tests/bench/run_scale_daemons.sh [BUILD_DIR] [NODES] [NU NV]
# NODE_MEMORY=512M caps every node (--memory).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
nodes="${2:-15}"
nu="${3:-4096}"
nv="${4:-2048}"
out="$here/results"
source "$here/daemons.sh"  # $work, $pids (killed at exit), await, hwm, start_cluster
mkdir -p "$out"

python3 "$root/scenes/gen_displaced.py" "$work/mesh.ply" --nu "$nu" --nv "$nv" --width 512 --height 512 > /dev/null
node_args=()
[ -n "${NODE_MEMORY:-}" ] && node_args=(--memory "$NODE_MEMORY")
start_cluster "$build" "$nodes" "${node_args[@]}"
base_kb=0
for p in "${node_pids[@]}"; do base_kb=$((base_kb + $(hwm "$p"))); done  # the daemons before any scene

start=$(date +%s.%N)
/usr/bin/time -f "%M" -o "$work/cli.rss" "$build/bin/treeray" render "$work/mesh.json" -o "$work/remote.pfm" \
  --coordinator "$coord" --stats "$work/remote.json" > /dev/null
wall=$(echo "$(date +%s.%N) - $start" | bc)
coord_kb=$(hwm "$coord_pid")
node_kb=()
for p in "${node_pids[@]}"; do node_kb+=("$(hwm "$p")"); done
{
  echo "process,cpu_s,peak_mb"
  echo "coordinator,$(cpu "$coord_pid"),$((coord_kb / 1024))"
  k=1
  for p in "${node_pids[@]}"; do echo "slot $k,$(cpu "$p"),$(($(hwm "$p") / 1024))"; k=$((k + 1)); done
} > "$out/scale_daemons_processes.csv"
placed=$(grep -m1 "placed" "$work/coordinator.log" || true)
grep -h "placed:" "$work"/node*.log | sort -t: -k2 -V > "$out/scale_daemons_placement.txt" || true
# Each daemon process with an empty scene, for the bytes per triangle.
for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
wait 2>/dev/null || true
pids=()
/usr/bin/time -f "%M" -o "$work/embedded.rss" "$build/bin/treeray" render "$work/mesh.json" -o "$work/embedded.pfm" \
  --stats "$work/embedded.json" > /dev/null
# The embedded render of one sphere with the same camera and image: what
# the embedded bytes per triangle are counted over.
python3 - "$work" <<'PY'
import json, sys
w = sys.argv[1]
j = json.load(open(f"{w}/mesh.json"))
j["objects"] = [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": j["objects"][0]["material"]}]
json.dump(j, open(f"{w}/empty.json", "w"))
PY
/usr/bin/time -f "%M" -o "$work/empty.rss" "$build/bin/treeray" render "$work/empty.json" -o "$work/empty.pfm" > /dev/null

python3 - "$work" "$nodes" "$wall" "$coord_kb" "$placed" "$base_kb" "${node_kb[@]}" > "$out/scale_daemons.csv" <<'PY'
import json, struct, sys
work, nodes, wall, coord_kb, placed, base_kb = sys.argv[1:7]
node_kb = [int(x) for x in sys.argv[7:]]
def pfm(path):
    with open(path, "rb") as f:
        kind = f.readline().strip(); w, h = map(int, f.readline().split()); scale = float(f.readline())
        data = f.read()
    fmt = ("<" if scale < 0 else ">") + "f" * (len(data) // 4)
    return struct.unpack(fmt, data)
a, b = pfm(f"{work}/remote.pfm"), pfm(f"{work}/embedded.pfm")
diff = max(abs(x - y) for x, y in zip(a, b))
r = json.load(open(f"{work}/remote.json")); e = json.load(open(f"{work}/embedded.json"))
tris = r["elements"]
cli_kb = int(open(f"{work}/cli.rss").read().split()[-1])
emb_kb = int(open(f"{work}/embedded.rss").read().split()[-1])
empty_kb = int(open(f"{work}/empty.rss").read().split()[-1])
node_per_tri = (sum(node_kb) - int(base_kb)) * 1024 / tris
emb_per_tri = (emb_kb - empty_kb) * 1024 / tris
print("triangles,nodes,wall_s,setup_s,trace_s,cli_peak_mb,coordinator_peak_mb,node_peak_mb_max,node_peak_mb_sum,"
      "node_bytes_per_triangle,embedded_peak_mb,embedded_bytes_per_triangle,nodes_over_embedded,embedded_wall_s,max_abs_diff")
print(f"{tris},{nodes},{float(wall):.2f},{r['seconds']['setup']:.2f},{r['seconds']['trace']:.2f},{cli_kb/1024:.0f},"
      f"{int(coord_kb)/1024:.0f},{max(node_kb)/1024:.0f},{sum(node_kb)/1024:.0f},{node_per_tri:.0f},"
      f"{emb_kb/1024:.0f},{emb_per_tri:.0f},{node_per_tri / emb_per_tri:.2f},{e['seconds']['wall']:.2f},{diff:.3g}")
print(f"# coordinator: {placed}", file=sys.stderr)
PY
column -s, -t "$out/scale_daemons.csv"
