#!/usr/bin/env bash
# Runs the core renderer's benchmarks and writes CSVs, plots and a report
# into tests/bench/results/. Usage: tests/bench/run.sh [BUILD_DIR]
# Every ratio is measured within one run of this script.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
bin="$build/bin"
out="$here/results"
mkdir -p "$out"
threads="$(nproc)"

# ONLY=SECTION[,SECTION...] runs only those of: error, embree, frame, povray.
only="${ONLY:-all}"
want() { [ "$only" = all ] || [[ ",$only," == *",$1,"* ]]; }
# The 1M-triangle displaced mesh (gen_displaced.py): 1024 x 1024 for the
# frame and POV-Ray sections, 512 x 512 (the same mesh) for error-time.
mesh_dir="$(mktemp -d)"
trap 'rm -rf "$mesh_dir"' EXIT
python3 "$root/scenes/gen_displaced.py" "$mesh_dir/displaced-1m.ply" --width 1024 --height 1024 > /dev/null
python3 - "$mesh_dir" <<'PY'
import json, sys
d = sys.argv[1]
s = json.load(open(f"{d}/displaced-1m.json"))
s["image"] = {"width": 512, "height": 512}
json.dump(s, open(f"{d}/displaced-1m-512.json", "w"))
PY

if want error; then
echo "== error against run time"
: > "$out/error_time.csv"
for s in cornell bunny; do
  "$bin/treeray_bench" error-time "$root/scenes/$s.json" "$out/error_time_$s.csv"
done
# The mesh: a reference of spp 64 (about 40 M rays) keeps this under a minute.
"$bin/treeray_bench" error-time "$mesh_dir/displaced-1m-512.json" "$out/error_time_mesh.csv" --spps 1,2,4,8,16 --ref 64
head -1 "$out/error_time_cornell.csv" > "$out/error_time.csv"
tail -q -n +2 "$out"/error_time_cornell.csv "$out"/error_time_bunny.csv "$out"/error_time_mesh.csv >> "$out/error_time.csv"
gnuplot <<GP
set terminal pngcairo size 900,420
set output "$out/error_time.png"
set datafile separator ","
set multiplot layout 1,2 title "treeray: image error against run time (reference: spp 256)"
set logscale xy
set xlabel "wall time (s)"
set ylabel "RMSE (display range [0,1])"
set grid
plot "$out/error_time_cornell.csv" skip 1 using 3:4 with linespoints title "cornell", \
     "$out/error_time_bunny.csv" skip 1 using 3:4 with linespoints title "bunny", \
     "$out/error_time_mesh.csv" skip 1 using 3:4 with linespoints title "1M mesh 512^2 (ref spp 64)"
unset logscale y
set ylabel "PSNR (dB)"
plot "$out/error_time_cornell.csv" skip 1 using 3:5 with linespoints title "cornell", \
     "$out/error_time_bunny.csv" skip 1 using 3:5 with linespoints title "bunny", \
     "$out/error_time_mesh.csv" skip 1 using 3:5 with linespoints title "1M mesh 512^2"
unset multiplot
GP
fi

if want embree; then
echo "== intersection throughput against raw Embree"
"$bin/treeray_bench" embree-raw "$root/scenes/bunny.json" "$out/embree_bunny.csv" --repeat 10
"$bin/treeray_bench" embree-raw "$root/scenes/stanford-dragon.json" "$out/embree_dragon.csv" --repeat 10
head -1 "$out/embree_bunny.csv" > "$out/embree_raw.csv"
tail -q -n +2 "$out/embree_bunny.csv" "$out/embree_dragon.csv" >> "$out/embree_raw.csv"

fi

size_of() {  # SCENE_JSON SCALE -> "W H"
  python3 -c "import json,sys; i=json.load(open('$1'))['image']; print(i['width'] * $2, i['height'] * $2)"
}

if want frame; then
echo "== whole frames against a raw-Embree tracer ($threads threads, alternating, median of 3)"
# treeray's embedded N = 1 and tests/bench/raw_frame.h render the same
# frame (same rays, counted) in one process; the ratio is of Mrays/s in
# the trace phase.
rm -f "$out/frame_raw.csv"
"$bin/treeray_bench" frame-raw "$mesh_dir/displaced-1m.json" "$out/frame_raw.csv" --threads "$threads"
for s in bunny stanford-dragon cornell spheres; do
  read -r W H < <(size_of "$root/scenes/$s.json" 4)
  "$bin/treeray_bench" frame-raw "$root/scenes/$s.json" "$out/frame_raw.csv" --threads "$threads" --width "$W" --height "$H"
done
fi

want povray || exit 0
echo "== against POV-Ray ($threads threads; whole processes, alternating, median of 3)"
# The scenes, and the mesh at 1024 x 1024. Each row: medians of three
# alternating runs of each renderer, the image difference, treeray's phase
# times (--stats) and its start-up (`treeray --help`).
/usr/bin/time -f "%e" -o "$mesh_dir/startup" "$bin/treeray" --help > /dev/null 2>&1 || true
startup=$(tail -1 "$mesh_dir/startup")
echo "scene,width,height,threads,treeray_s,povray_s,speedup,rmse,psnr_db,load_s,setup_s,trace_s,startup_s" > "$out/povray.csv"
pov_row() {  # SCENE_JSON NAME W H
  local json="$1" s="$2" w="$3" h="$4" dir
  dir="$(dirname "$json")"
  "$bin/treeray_bench" export-pov "$json" "$out/$s.pov"
  local times=()
  for round in 1 2 3; do
    t0=$(date +%s.%N)
    "$bin/treeray" render "$json" -o "$out/${s}_treeray_$w.png" --width "$w" --height "$h" --threads "$threads" \
      --stats "$out/${s}_stats.json" > /dev/null
    t1=$(date +%s.%N)
    (cd "$dir" && povray "+I$out/$s.pov" "+O$out/${s}_povray_$w.png" +W"$w" +H"$h" +WT"$threads" -D -A +FN -GA > /dev/null 2>&1)
    t2=$(date +%s.%N)
    times+=("$t0" "$t1" "$t2")
  done
  diff=$("$bin/treeray_bench" compare "$out/${s}_treeray_$w.png" "$out/${s}_povray_$w.png")
  rmse=$(sed -E 's/.*rmse=([^ ]+).*/\1/' <<< "$diff"); psnr=$(sed -E 's/.*psnr_db=([^ ]+).*/\1/' <<< "$diff")
  python3 - "$s" "$w" "$h" "$threads" "$rmse" "$psnr" "$out/${s}_stats.json" "$startup" "${times[@]}" >> "$out/povray.csv" <<'PY'
import json, statistics, sys
s, w, h, th, rmse, psnr, stats, startup = sys.argv[1:9]
t = [float(x) for x in sys.argv[9:]]
tr = statistics.median(t[i + 1] - t[i] for i in range(0, len(t), 3))
pv = statistics.median(t[i + 2] - t[i + 1] for i in range(0, len(t), 3))
sec = json.load(open(stats))["seconds"]
print(f"{s},{w},{h},{th},{tr:.3f},{pv:.3f},{pv/tr:.2f},{rmse},{psnr},{sec['load']:.3f},{sec['setup']:.3f},"
      f"{sec['trace']:.3f},{startup}")
PY
  rm -f "$out/$s.pov" "$out/${s}_stats.json"
}
for s in bunny stanford-dragon cornell spheres; do
  read -r W H < <(size_of "$root/scenes/$s.json" 1)
  for scale in 1 4; do pov_row "$root/scenes/$s.json" "$s" $((W * scale)) $((H * scale)); done
done
pov_row "$mesh_dir/displaced-1m.json" displaced-1m 1024 1024
cat "$out/povray.csv"
echo "results in $out"
