#!/usr/bin/env bash
# Films that follow the strip (issue 29): a large one-pass frame of the
# bunny (default 7680 x 4320) over N daemons (default 7) from `treeray
# render --coordinator`, and a two-sphere scene at that size embedded at
# N = 1. Writes results/film.csv: the peak resident set (VmHWM) of the
# coordinator, of every node over its own idle peak, and of the CLI, in
# MB and in bytes per pixel; the embedded render's peak over the same
# scene's at 16 x 16 (the start-up), per pixel; and wall times. Then the
# same frame at spp 2, progressive and tiled (--passes 2 --tiles 2), on the same
# daemons: results/film_progressive.csv, the same peaks after it (a
# process's peak only grows, so the coordinator's is the larger of the two
# frames').
# Usage: tests/bench/run_film.sh [BUILD_DIR] [NODES] [WIDTH HEIGHT]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
nodes="${2:-7}"
width="${3:-7680}"
height="${4:-4320}"
out="$here/results"
source "$here/daemons.sh"  # $work, $pids (killed at exit), await, hwm, start_cluster
mkdir -p "$out"

start_cluster "$build" "$nodes"
idle=()
for p in "${node_pids[@]}"; do idle+=("$(hwm "$p")"); done
coord_idle=$(hwm "$coord_pid")

start=$(date +%s.%N)
/usr/bin/time -f "%M" -o "$work/cli.rss" "$build/bin/treeray" render "$root/scenes/bunny.json" \
  --width "$width" --height "$height" -o "$work/remote.pfm" --coordinator "$coord" > /dev/null
remote_wall=$(echo "$(date +%s.%N) - $start" | bc)
coord_kb=$(hwm "$coord_pid")
over=()
k=0
for p in "${node_pids[@]}"; do over+=($(($(hwm "$p") - idle[k]))); k=$((k + 1)); done

start=$(date +%s.%N)
/usr/bin/time -f "%M" -o "$work/cli_passes.rss" "$build/bin/treeray" render "$root/scenes/bunny.json" \
  --width "$width" --height "$height" --spp 2 --passes 2 --tiles 2 -o "$work/passes.pfm" \
  --coordinator "$coord" > /dev/null
passes_wall=$(echo "$(date +%s.%N) - $start" | bc)
passes_coord_kb=$(hwm "$coord_pid")
passes_over=()
k=0
for p in "${node_pids[@]}"; do passes_over+=($(($(hwm "$p") - idle[k]))); k=$((k + 1)); done
python3 - "$width" "$height" "$passes_wall" "$passes_coord_kb" "$coord_idle" \
  "$(tail -1 "$work/cli_passes.rss")" "${passes_over[@]}" > "$out/film_progressive.csv" <<'PY'
import sys
w, h = int(sys.argv[1]), int(sys.argv[2])
wall = float(sys.argv[3])
coord_kb, coord_idle, cli_kb = (int(x) for x in sys.argv[4:7])
over = [int(x) for x in sys.argv[7:]]
mb = lambda kb: kb / 1024
print("width,height,passes,tiles,remote_wall_s,coordinator_peak_mb,coordinator_over_idle_mb,"
      "node_over_idle_mb_max,node_over_idle_mb_mean,cli_peak_mb,cli_bytes_per_pixel")
print(f"{w},{h},2,2,{wall:.1f},{mb(coord_kb):.0f},{mb(coord_kb - coord_idle):.0f},"
      f"{mb(max(over)):.0f},{mb(sum(over) / len(over)):.0f},{mb(cli_kb):.0f},{cli_kb * 1024 / (w * h):.1f}")
PY

cat > "$work/two.json" <<'JSON'
{"image": {"width": 16, "height": 16},
 "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
 "materials": {"red": {"diffuse": [0.8, 0.2, 0.2]}, "white": {"diffuse": [0.8, 0.8, 0.8]}},
 "lights": [{"type": "point", "position": [2, 3, 4], "color": [10, 10, 10], "falloff": "inverse_square"}],
 "objects": [{"type": "sphere", "center": [-0.7, 0, 0], "radius": 0.6, "material": "red"},
             {"type": "sphere", "center": [0.7, 0, 0], "radius": 0.6, "material": "white"}]}
JSON
/usr/bin/time -f "%M" -o "$work/small.rss" "$build/bin/treeray" render "$work/two.json" -o "$work/small.pfm" > /dev/null
start=$(date +%s.%N)
/usr/bin/time -f "%M" -o "$work/big.rss" "$build/bin/treeray" render "$work/two.json" \
  --width "$width" --height "$height" -o "$work/big.pfm" > /dev/null
embedded_wall=$(echo "$(date +%s.%N) - $start" | bc)

python3 - "$width" "$height" "$remote_wall" "$embedded_wall" "$coord_kb" "$coord_idle" \
  "$(tail -1 "$work/cli.rss")" "$(tail -1 "$work/small.rss")" "$(tail -1 "$work/big.rss")" "${over[@]}" \
  > "$out/film.csv" <<'PY'
import sys
w, h = int(sys.argv[1]), int(sys.argv[2])
remote_wall, embedded_wall = float(sys.argv[3]), float(sys.argv[4])
coord_kb, coord_idle, cli_kb, small_kb, big_kb = (int(x) for x in sys.argv[5:10])
over = [int(x) for x in sys.argv[10:]]
px = w * h
mb = lambda kb: kb / 1024
print("width,height,pixels,remote_wall_s,coordinator_peak_mb,coordinator_over_idle_mb,"
      "node_over_idle_mb_max,node_over_idle_mb_mean,cli_peak_mb,cli_bytes_per_pixel,"
      "embedded_wall_s,embedded_peak_mb,embedded_startup_mb,embedded_bytes_per_pixel")
print(f"{w},{h},{px},{remote_wall:.1f},{mb(coord_kb):.0f},{mb(coord_kb - coord_idle):.0f},"
      f"{mb(max(over)):.0f},{mb(sum(over) / len(over)):.0f},{mb(cli_kb):.0f},{cli_kb * 1024 / px:.1f},"
      f"{embedded_wall:.1f},{mb(big_kb):.0f},{mb(small_kb):.0f},{(big_kb - small_kb) * 1024 / px:.1f}")
PY
cat "$out/film.csv"
cat "$out/film_progressive.csv"
