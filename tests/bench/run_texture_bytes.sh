#!/usr/bin/env bash
# Texture bytes per slot (issue "Bring your own scene"): a textured model
# in one corner of a field of 2,025 plain spheres, and gltf-textured.json
# (the model in the middle, its floor under everything), embedded at
# N = 1, 7, 15 and 63, with ancestors' copies only and with the whole
# scene copied to every slot. For each: how many slots hold textures, the
# most one holds, the sum over slots against N x the scene's, and whether
# the image equals N = 1's bit for bit. Writes results/texture_bytes.csv
# and prints it as a table.
# Usage: tests/bench/run_texture_bytes.sh [BUILD_DIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
ln -s "$root/scenes/meshes" "$work/meshes"
python3 - "$work/corner.json" <<'PY'
import json, sys
objs = [{"type": "gltf", "file": "meshes/tiles.gltf", "name": "model",
         "transform": [0.25, 0, 0, 8, 0, 0.25, 0, 0, 0, 0, 0.25, 8, 0, 0, 0, 1]}]
objs += [{"type": "sphere", "radius": 0.15, "center": [-9 + 0.4 * i, 0.15, -9 + 0.4 * j]}
         for i in range(45) for j in range(45)]
json.dump({"image": {"width": 320, "height": 240},
           "camera": {"position": [0, 14, 16], "look_at": [0, 0, 0], "vfov_deg": 50},
           "lights": [{"type": "directional", "direction": [-0.3, -1, -0.4], "color": [1, 1, 1]}],
           "objects": objs}, open(sys.argv[1], "w"))
PY
cp "$root/scenes/gltf-textured.json" "$work/middle.json"
csv="$here/results/texture_bytes.csv"
echo "scene,nodes,copies,slots_holding,slots_holding_none,max_slot_bytes,sum_bytes,scene_bytes,bit_identical_to_n1" > "$csv"
for scene in corner middle; do
  "$build/bin/treeray" render "$work/$scene.json" --threads 2 -o "$work/one.f64" \
    --stats "$work/one.json" > /dev/null
  for nodes in 7 15 63; do
    for whole in false true; do
      "$build/bin/treeray" render "$work/$scene.json" --threads 2 --nodes "$nodes" \
        --whole_copies="$whole" -o "$work/n.f64" --stats "$work/n.json" > /dev/null
      same=$(cmp -s "$work/one.f64" "$work/n.f64" && echo yes || echo no)
      python3 - "$work/one.json" "$work/n.json" "$scene" "$nodes" "$whole" "$same" >> "$csv" <<'PY'
import json, sys
one, n = (json.load(open(p)) for p in sys.argv[1:3])
scene_bytes = one["slots"][0]["texture_bytes"]
b = [s.get("texture_bytes", 0) for s in n["slots"]]
copies = "whole scene" if sys.argv[5] == "true" else "ancestors"
print(",".join(map(str, [sys.argv[3], sys.argv[4], copies, sum(x > 0 for x in b),
                         sum(x == 0 for x in b), max(b), sum(b), scene_bytes, sys.argv[6]])))
PY
    done
  done
done
column -s, -t "$csv"
echo "wrote $csv"

# What sampling costs: gltf-textured.json against the same scene with its
# maps taken out (the factors kept), embedded N = 1, 640x480, spp 4,
# alternating, medians of 5 trace times; the RMSE says how much the maps
# change the image.
python3 - "$root/scenes/meshes/tiles.gltf" "$work/meshes-plain" <<'PY'
import json, os, shutil, sys
src, out = sys.argv[1], sys.argv[2]
os.makedirs(out)
for f in ("tiles.bin", "tiles-checker.png"):
    shutil.copy(os.path.join(os.path.dirname(src), f), out)
g = json.load(open(src))
for m in g["materials"]:
    m.get("pbrMetallicRoughness", {}).pop("baseColorTexture", None)
    m.pop("emissiveTexture", None)
json.dump(g, open(os.path.join(out, "tiles.gltf"), "w"))
PY
sed 's#meshes/tiles.gltf#meshes-plain/tiles.gltf#' "$work/middle.json" > "$work/middle-plain.json"
cost="$here/results/texture_cost.csv"
echo "round,textured_trace_seconds,plain_trace_seconds" > "$cost"
for round in 1 2 3 4 5; do
  for kind in textured plain; do
    scene="$work/middle.json"; [ "$kind" = plain ] && scene="$work/middle-plain.json"
    "$build/bin/treeray" render "$scene" --threads 2 --width 640 --height 480 --spp 4 \
      -o "$work/$kind.f64" --stats "$work/$kind.json" > /dev/null
  done
  python3 -c "
import json, sys
t, p = (json.load(open('$work/' + k + '.json'))['seconds']['trace'] for k in ('textured', 'plain'))
print('$round,%.4f,%.4f' % (t, p))" >> "$cost"
done
echo "maps against none: $("$build/bin/treeray_bench" compare "$work/textured.f64" "$work/plain.f64")"
python3 - "$cost" <<'PY'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
t = statistics.median(float(r["textured_trace_seconds"]) for r in rows)
p = statistics.median(float(r["plain_trace_seconds"]) for r in rows)
print("textured %.4f s, plain %.4f s, ratio %.3f (medians of %d alternating)" % (t, p, t / p, len(rows)))
PY
echo "wrote $cost"
