#!/usr/bin/env bash
# Load and setup of the 1M-triangle mesh, two builds alternating: one
# process each, 64x64, spp 1 (the trace is negligible), ROUNDS rounds.
# Writes results/setup_runs.csv (every run) and results/setup.csv
# (min / median / max of load, setup and wall seconds; peak resident set).
# Usage: MESH=path/to/displaced-1m.json tests/bench/run_setup.sh OLD_BUILD NEW_BUILD [ROUNDS]
#   (OLD_BUILD: e.g. git worktree add /tmp/old HEAD~1 && cmake -S /tmp/old -B /tmp/old/build ...)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
old="$1"
new="$2"
rounds="${3:-7}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
source "$here/bench_mesh.sh"
mesh="$(bench_mesh "$work")"
runs="$here/results/setup_runs.csv"
echo "build,round,load_s,setup_s,wall_s,peak_resident_bytes" > "$runs"
for r in $(seq "$rounds"); do
  for b in old new; do
    dir="$old"
    [ "$b" = new ] && dir="$new"
    "$dir/bin/treeray" render "$mesh" -o "$work/ab.pfm" --spp 1 --width 64 --height 64 \
      --stats "$work/ab.json" > /dev/null 2>&1
    python3 - "$b" "$r" "$work/ab.json" >> "$runs" <<'PY'
import json, sys
b, r, path = sys.argv[1:]
j = json.load(open(path))
s = j["seconds"]
print(f"{b},{r},{s['load']:.3f},{s['setup']:.3f},{s['wall']:.3f},{j['peak_resident_bytes']}")
PY
  done
done
python3 - "$runs" "$here/results/setup.csv" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
with open(sys.argv[2], "w") as f:
    f.write("build,measure,min,median,max\n")
    for b in ("old", "new"):
        g = [r for r in rows if r["build"] == b]
        for k in ("load_s", "setup_s", "wall_s", "peak_resident_bytes"):
            v = sorted(float(r[k]) for r in g)
            f.write(f"{b},{k},{v[0]:.3f},{statistics.median(v):.3f},{v[-1]:.3f}\n")
print(open(sys.argv[2]).read())
PY
