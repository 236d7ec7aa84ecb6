#!/usr/bin/env bash
# Big scenes (issue 9): memory per element and time to first pixel. Makes
# the displaced mesh at 1M triangles (gen_displaced.py, binary PLY) and a
# one-sphere scene with the same camera and lights (the "empty" render),
# renders both embedded at N = 1, 256 x 256, spp 1, and writes
# results/scale.csv: peak resident set (getrusage via /usr/bin/time),
# bytes per triangle over the empty render's, and the phase times.
# With SPHERES set (e.g. SPHERES=1000000), also gen_spheres.py's scene of
# that many spheres, per sphere over the same empty render.
# Usage: [SPHERES=N] tests/bench/run_scale.sh [BUILD_DIR] [NU NV]   (default 1024 512: 1M triangles)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
nu="${2:-1024}"
nv="${3:-512}"
out="$here/results"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
python3 "$root/scenes/gen_displaced.py" "$work/mesh.ply" --nu "$nu" --nv "$nv" > /dev/null
python3 - "$work" <<'PY'
import json, sys
w = sys.argv[1]
j = json.load(open(f"{w}/mesh.json"))
j["objects"] = [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": j["objects"][0]["material"]}]
json.dump(j, open(f"{w}/empty.json", "w"))
PY
echo "scene,elements,peak_rss_kb,bytes_per_element_over_empty,load_s,setup_s,first_pixel_s,trace_s,wall_s" > "$out/scale.csv"
base=""
scenes="empty mesh"
if [ -n "${SPHERES:-}" ]; then
  python3 "$root/scenes/gen_spheres.py" --count "$SPHERES" --seed 1 -o "$work/spheres.json"
  scenes="$scenes spheres"
fi
for s in $scenes; do
  /usr/bin/time -f "%M" -o "$work/$s.rss" "$build/bin/treeray" render "$work/$s.json" -o "$work/$s.png" \
    --width 256 --height 256 --spp 1 --stats "$work/$s.stats.json" > /dev/null
  python3 - "$s" "$work/$s.rss" "$work/$s.stats.json" "$base" >> "$out/scale.csv" <<'PY'
import json, sys
name, rss_path, stats_path, base = sys.argv[1:]
rss = int(open(rss_path).read().split()[-1])
j = json.load(open(stats_path))
per = (rss - int(base)) * 1024 / j["elements"] if base else 0
s = j["seconds"]
print(f"{name},{j['elements']},{rss},{per:.0f},{s['load']:.3f},{s['setup']:.3f},{s['first_pixel']:.3f},{s['trace']:.3f},{s['wall']:.3f}")
PY
  [ -n "$base" ] || base=$(cut -d, -f3 < <(tail -1 "$out/scale.csv"))
done
column -s, -t "$out/scale.csv"
