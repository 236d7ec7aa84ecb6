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

echo "== error against run time"
: > "$out/error_time.csv"
for s in cornell bunny; do
  "$bin/treeray_bench" error-time "$root/scenes/$s.json" "$out/error_time_$s.csv"
done
head -1 "$out/error_time_cornell.csv" > "$out/error_time.csv"
tail -q -n +2 "$out"/error_time_cornell.csv "$out"/error_time_bunny.csv >> "$out/error_time.csv"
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
     "$out/error_time_bunny.csv" skip 1 using 3:4 with linespoints title "bunny"
unset logscale y
set ylabel "PSNR (dB)"
plot "$out/error_time_cornell.csv" skip 1 using 3:5 with linespoints title "cornell", \
     "$out/error_time_bunny.csv" skip 1 using 3:5 with linespoints title "bunny"
unset multiplot
GP

echo "== intersection throughput against raw Embree"
"$bin/treeray_bench" embree-raw "$root/scenes/bunny.json" "$out/embree_bunny.csv" --repeat 10
"$bin/treeray_bench" embree-raw "$root/scenes/stanford-dragon.json" "$out/embree_dragon.csv" --repeat 10
head -1 "$out/embree_bunny.csv" > "$out/embree_raw.csv"
tail -q -n +2 "$out/embree_bunny.csv" "$out/embree_dragon.csv" >> "$out/embree_raw.csv"

echo "== against POV-Ray ($threads threads)"
echo "scene,width,height,threads,treeray_s,povray_s,speedup,rmse,psnr_db" > "$out/povray.csv"
for s in bunny stanford-dragon cornell; do
  "$bin/treeray_bench" export-pov "$root/scenes/$s.json" "$out/$s.pov"
  read -r W H < <(python3 -c "import json,sys; i=json.load(open('$root/scenes/$s.json'))['image']; print(i['width'], i['height'])")
  for scale in 1 4; do
    w=$((W * scale)); h=$((H * scale))
    t0=$(date +%s.%N)
    "$bin/treeray" render "$root/scenes/$s.json" -o "$out/${s}_treeray_$w.png" --width $w --height $h --threads "$threads" > /dev/null
    t1=$(date +%s.%N)
    (cd "$out" && povray "+I$s.pov" "+O${s}_povray_$w.png" +W$w +H$h +WT$threads -D -A +FN -GA > /dev/null 2>&1)
    t2=$(date +%s.%N)
    diff=$("$bin/treeray_bench" compare "$out/${s}_treeray_$w.png" "$out/${s}_povray_$w.png")
    rmse=$(sed -E 's/.*rmse=([^ ]+).*/\1/' <<< "$diff"); psnr=$(sed -E 's/.*psnr_db=([^ ]+).*/\1/' <<< "$diff")
    python3 - "$s" $w $h "$threads" "$t0" "$t1" "$t2" "$rmse" "$psnr" >> "$out/povray.csv" <<'PY'
import sys
s, w, h, th, t0, t1, t2, rmse, psnr = sys.argv[1:]
tr, pv = float(t1) - float(t0), float(t2) - float(t1)
print(f"{s},{w},{h},{th},{tr:.3f},{pv:.3f},{pv/tr:.2f},{rmse},{psnr}")
PY
  done
  rm -f "$out/$s.pov"
done
cat "$out/povray.csv"
echo "results in $out"
