#!/usr/bin/env bash
# One scene's slot CPU at N slots, two builds alternating: one embedded
# `treeray render --nodes N --stats` process each (spp 4), ROUNDS rounds.
# Writes results/slot_cpu_ab_<scene>_n<N>.csv: every run's slot CPU per ray,
# busiest slot's CPU, summed slot CPU, modelled speedup and trace seconds;
# prints the medians and whether the two builds' images are the same bytes.
# ARGS, when set, goes to every render (e.g. "--whole_copies=false
# --balance_rounds 8"), and TAG then names the CSV apart.
# Usage: [ARGS=... TAG=...] tests/bench/run_slot_cpu_ab.sh OLD_BUILD NEW_BUILD SCENE.json N [ROUNDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
old="$1"
new="$2"
scene="$3"
n="$4"
rounds="${5:-3}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
name="$(basename "$scene" .json)"
out="$here/results/slot_cpu_ab_${name}${TAG:+_$TAG}_n$n.csv"
echo "build,round,slot_cpu_us_per_ray,max_slot_cpu_s,sum_slot_cpu_s,modelled_speedup,trace_s" > "$out"
for r in $(seq "$rounds"); do
  for b in old new; do
    dir="$old"
    [ "$b" = new ] && dir="$new"
    "$dir/bin/treeray" render "$scene" -o "$work/$b.pfm" --spp 4 --nodes "$n" \
      --stats "$work/s.json" ${ARGS:-} > /dev/null 2>&1
    python3 - "$work/s.json" "$b" "$r" >> "$out" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"{sys.argv[2]},{sys.argv[3]},{s['slot_cpu_us_per_ray']:.4f},{s['slot_cpu_max_seconds']:.4f},"
      f"{s['slot_cpu_seconds']:.4f},{s['modelled_speedup']:.3f},{s['seconds']['trace']:.4f}")
PY
  done
done
same=0
cmp -s "$work/old.pfm" "$work/new.pfm" && same=1
python3 - "$out" "$same" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
keys = ("slot_cpu_us_per_ray", "max_slot_cpu_s", "sum_slot_cpu_s", "modelled_speedup", "trace_s")
for k in keys:
    o = statistics.median(float(r[k]) for r in rows if r["build"] == "old")
    n = statistics.median(float(r[k]) for r in rows if r["build"] == "new")
    print(f"median {k}: old {o:.4g}, new {n:.4g}, new/old {n / o:.3f}")
print(f"same image: {sys.argv[2]}")
PY
