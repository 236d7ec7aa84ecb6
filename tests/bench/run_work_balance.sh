#!/usr/bin/env bash
# Work-aware balancing (coordinator/work_balance.h) on the 1M-triangle
# displaced mesh at 512x512, spp 4, embedded N = 7, 15, 63, ancestors'
# copies (the mesh is too big for whole copies): the placement by counts
# against the same frame after up to BALANCE (8) probe frames that place
# again by per-slot CPU, alternating, ROUNDS rounds. Writes
# results/work_balance_runs.csv (every run) and results/work_balance.csv
# (medians): the frame's modelled speedup (Σ slot CPU / busiest slot's),
# the first probe's, probes and placements, their seconds, trace seconds,
# slot CPU per ray, and whether the image is the counts placement's bit
# for bit (it must be: RMSE 0).
# Usage: MESH=path/to/displaced-1m.json tests/bench/run_work_balance.sh [BUILD_DIR] [ROUNDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
rounds="${2:-1}"
balance="${BALANCE:-8}"
layouts="${LAYOUTS:-7 15 63}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
source "$here/bench_mesh.sh"
mesh="$(bench_mesh "$work" --width 512 --height 512)"
out="$here/results"
mkdir -p "$out"
runs="$out/work_balance_runs.csv"
echo "round,nodes,placement,modelled_speedup,first_probe_speedup,probes,placements,balance_s,trace_s,slot_cpu_us_per_ray,same_image" > "$runs"
for r in $(seq "$rounds"); do
  for n in $layouts; do
    for b in 0 "$balance"; do
      "$build/bin/treeray" render "$mesh" -o "$work/n$n-b$b.pfm" --spp 4 --nodes "$n" --whole_copies=false \
        --balance_rounds "$b" --stats "$work/s.json" > /dev/null 2>&1
      same=1
      [ "$b" = 0 ] || cmp -s "$work/n$n-b0.pfm" "$work/n$n-b$b.pfm" || same=0
      python3 - "$r" "$n" "$b" "$same" "$work/s.json" >> "$runs" <<'PY'
import json, sys
r, n, b, same, path = sys.argv[1:]
j = json.load(open(path))
wb = j.get("work_balance", {})
print(f"{r},{n},{'counts' if b == '0' else 'work'},{j['modelled_speedup']:.2f},"
      f"{wb.get('first_modelled_speedup', j['modelled_speedup']):.2f},{wb.get('probes', 0)},"
      f"{wb.get('placements', 0)},{wb.get('seconds', 0):.1f},{j['seconds']['trace']:.3f},"
      f"{j['slot_cpu_us_per_ray']:.3f},{same}")
PY
    done
  done
done
python3 - "$runs" "$out/work_balance.csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
keys = ["modelled_speedup", "first_probe_speedup", "probes", "placements", "balance_s", "trace_s", "slot_cpu_us_per_ray"]
with open(sys.argv[2], "w") as f:
    f.write("nodes,placement," + ",".join(keys) + ",same_image,rounds\n")
    for n in dict.fromkeys(r["nodes"] for r in rows):
        for p in ("counts", "work"):
            g = [r for r in rows if r["nodes"] == n and r["placement"] == p]
            med = [statistics.median(float(r[k]) for r in g) for k in keys]
            same = min(int(r["same_image"]) for r in g)
            f.write(f"{n},{p}," + ",".join(f"{m:.3f}" for m in med) + f",{same},{len(g)}\n")
print(open(sys.argv[2]).read())
PY
