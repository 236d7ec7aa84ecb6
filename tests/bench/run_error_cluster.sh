#!/usr/bin/env bash
# Error against run time, cluster-wide (issue 15): one scene, an spp sweep
# rendered three ways in one run: embedded at N = 1, embedded at N = 7,
# and a 7-daemon cluster on 127.0.0.1 (treeray-coordinator plus 7
# treeray-node). Every image of one spp is the same bit for bit in all
# three (the layout never changes a sample), so the error is the same and
# only the time differs: the plot shows what distribution costs in quality
# per second. Error: RMSE / PSNR over [0,1] against an embedded N = 1
# render at the reference spp. Wall seconds are the CLI's (load, placement
# or upload, and tracing); the cluster's scene is uploaded and placed once
# before the sweep (that first render's wall time is printed apart).
# Writes results/error_cluster.csv and results/error_cluster.png, and
# results/tiles_overhead.csv (what --tiles and --passes cost there).
# Usage: tests/bench/run_error_cluster.sh [BUILD_DIR] [SCENE] [WIDTH HEIGHT] [SPPS] [REF_SPP]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
scene="${2:-$root/scenes/bunny.json}"
width="${3:-320}"; height="${4:-240}"
spps="${5:-1 2 4 8 16}"
ref="${6:-64}"
out="$here/results"
source "$here/daemons.sh"
mkdir -p "$out"
cli="$build/bin/treeray"
"$build/bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes 7 2> "$work/coordinator.log" & pids+=($!)
coord=$(await "$work/coordinator.log" "ready on" | sed -E 's/.*ready on ([0-9.:]+),.*/\1/')
for k in $(seq 7); do
  "$build/bin/treeray-node" --listen 127.0.0.1:0 --coordinator "$coord" --slot "$k" 2> "$work/node$k.log" & pids+=($!)
done
for k in $(seq 7); do await "$work/node$k.log" "ready at" > /dev/null; done

size="--width $width --height $height"
"$cli" render "$scene" -o "$work/ref.pfm" $size --spp "$ref" > /dev/null
# The cluster gets the scene first (upload and placement, timed apart), so
# that each row below measures a frame of a placed scene.
"$cli" render "$scene" -o "$work/warm.pfm" $size --spp 1 --coordinator "$coord" --stats "$work/warm.json" > /dev/null
echo "config,spp,wall_s" > "$work/times.csv"
for spp in $spps; do
  for config in n1 n7 daemons; do
    case $config in
      n1) args="--nodes 1" ;;
      n7) args="--nodes 7" ;;
      daemons) args="--coordinator $coord" ;;
    esac
    "$cli" render "$scene" -o "$work/$config-$spp.pfm" $size --spp "$spp" $args --stats "$work/$config-$spp.json" > /dev/null
    echo "$config,$spp,$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['seconds']['wall'])" "$work/$config-$spp.json")" >> "$work/times.csv"
  done
done

# What --tiles and --passes cost on the daemons: the same 8-spp frame whole,
# in 8 and 32 tiles, and in 4 passes of 8 tiles (each tile one more frame
# start, poll and collect); each image must equal the whole frame's.
echo "tiles,passes,wall_s,same_bits" > "$out/tiles_overhead.csv"
"$cli" render "$scene" -o "$work/tiles-whole.pfm" $size --spp 8 --coordinator "$coord" --stats "$work/tw.json" > /dev/null
for tp in "1 1" "8 1" "32 1" "8 4" "1 1"; do
  set -- $tp
  "$cli" render "$scene" -o "$work/tiles.pfm" $size --spp 8 --tiles "$1" --passes "$2" --coordinator "$coord" \
    --stats "$work/t.json" > /dev/null
  same=$(cmp -s "$work/tiles.pfm" "$work/tiles-whole.pfm" && echo 1 || echo 0)
  echo "$1,$2,$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['seconds']['wall'])" "$work/t.json"),$same" \
    >> "$out/tiles_overhead.csv"
done
cat "$out/tiles_overhead.csv"

python3 - "$work" "$out" "$scene" "$width" "$height" "$ref" <<'PY'
import csv, math, struct, sys
work, out, scene, width, height, ref = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], sys.argv[6]
def pfm(path):
    with open(path, "rb") as f:
        f.readline(); f.readline(); scale = float(f.readline()); data = f.read()
    return struct.unpack(("<" if scale < 0 else ">") + "f" * (len(data) // 4), data)
reference = pfm(f"{work}/ref.pfm")
clamp = lambda v: min(1.0, max(0.0, v))
rows = []
for r in csv.DictReader(open(f"{work}/times.csv")):
    img = pfm(f"{work}/{r['config']}-{r['spp']}.pfm")
    same = img == pfm(f"{work}/n1-{r['spp']}.pfm")
    mse = sum((clamp(a) - clamp(b)) ** 2 for a, b in zip(img, reference)) / len(img)
    rmse = math.sqrt(mse)
    rows.append((r["config"], int(r["spp"]), float(r["wall_s"]), rmse, 20 * math.log10(1 / rmse) if rmse > 0 else float("inf"), same))
with open(f"{out}/error_cluster.csv", "w") as f:
    f.write("config,spp,wall_s,rmse,psnr_db,same_bits_as_n1\n")
    for r in rows: f.write(f"{r[0]},{r[1]},{r[2]:.4f},{r[3]:.6g},{r[4]:.2f},{int(r[5])}\n")
    for c in ("n1", "n7", "daemons"):
        with open(f"{work}/{c}.dat", "w") as d:
            for r in rows:
                if r[0] == c: d.write(f"{r[2]} {r[3]}\n")
import json
warm = json.load(open(f"{work}/warm.json"))
print(f"scene {scene} at {width}x{height}, reference spp {ref}; the cluster's first render (upload, placement, "
      f"spp 1): {warm['seconds']['wall']:.3f} s wall")
print("config   spp  wall s   RMSE      PSNR  same bits as N=1")
for r in rows: print(f"{r[0]:8} {r[1]:3} {r[2]:7.3f} {r[3]:9.5f} {r[4]:6.2f}  {r[5]}")
PY
gnuplot <<GP
set terminal pngcairo size 900,560
set output "$out/error_cluster.png"
set title "Error against wall time: $(basename "$scene") ${width}x${height}, spp $spps, reference spp $ref"
set xlabel "wall seconds (the CLI's)"; set ylabel "RMSE against the reference"
set logscale xy; set grid; set key top right
plot "$work/n1.dat" using 1:2 with linespoints title "embedded, N = 1", \
     "$work/n7.dat" using 1:2 with linespoints title "embedded, N = 7", \
     "$work/daemons.dat" using 1:2 with linespoints title "7 daemons + coordinator on 127.0.0.1"
GP
echo "wrote $out/error_cluster.csv and $out/error_cluster.png"
