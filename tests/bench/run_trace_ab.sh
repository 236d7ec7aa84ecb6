#!/usr/bin/env bash
# One scene's trace phase and whole process, two builds alternating: one
# `treeray render` process each (embedded N = 1, the scene's own spp),
# ROUNDS rounds. Writes results/trace_ab_<scene>.csv: every run's trace and
# wall seconds, then the medians of both, and whether the two builds'
# images are the same bytes.
# Usage: tests/bench/run_trace_ab.sh OLD_BUILD NEW_BUILD SCENE.json WIDTH HEIGHT [ROUNDS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
old="$1"
new="$2"
scene="$3"
w="$4"
h="$5"
rounds="${6:-5}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
name="$(basename "$scene" .json)"
out="$here/results/trace_ab_$name.csv"
echo "build,round,trace_s,wall_s" > "$out"
for r in $(seq "$rounds"); do
  for b in old new; do
    dir="$old"
    [ "$b" = new ] && dir="$new"
    "$dir/bin/treeray" render "$scene" -o "$work/$b.pfm" --width "$w" --height "$h" \
      --stats "$work/s.json" > /dev/null 2>&1
    python3 -c "import json,sys; s=json.load(open(sys.argv[1]))['seconds']; print(f\"$b,$r,{s['trace']:.3f},{s['wall']:.3f}\")" \
      "$work/s.json" >> "$out"
  done
done
same=0
cmp -s "$work/old.pfm" "$work/new.pfm" && same=1
python3 - "$out" "$same" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
med = {(b, k): statistics.median(float(r[k]) for r in rows if r["build"] == b)
       for b in ("old", "new") for k in ("trace_s", "wall_s")}
line = "; ".join(
    f"median {k[:-2]} s: old {med['old', k]:.3f}, new {med['new', k]:.3f}, new/old {med['new', k] / med['old', k]:.3f}"
    for k in ("trace_s", "wall_s")) + f"; same image: {sys.argv[2]}"
open(sys.argv[1], "a").write("# " + line + "\n")
print(line)
PY
