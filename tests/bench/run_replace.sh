#!/usr/bin/env bash
# A node placed again (issue 29): a 301k-triangle grid placed over N
# daemons (default 3) at --memory M (default 32M), then two more scenes
# that differ only in a material, so that each upload places the whole
# tree again. Prints per node its peak (VmHWM) and resident set (VmRSS)
# over its idle peak after each placement: a node that frees its last
# tree stays near the first placement's figure.
# Usage: tests/bench/run_replace.sh [BUILD_DIR] [NODES] [MEMORY]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../../build}"
nodes="${2:-3}"
memory="${3:-32M}"
source "$here/daemons.sh"  # $work, $pids (killed at exit), await, hwm, start_cluster

python3 - "$work/grid.ply" <<'PY'
import array, math, struct, sys
n = 388  # as tests/testing/test_support.cc's WriteGridPly: 301,088 triangles
with open(sys.argv[1], "wb") as f:
    f.write((f"ply\nformat binary_little_endian 1.0\nelement vertex {(n + 1) ** 2}\n"
             "property float x\nproperty float y\nproperty float z\n"
             f"element face {2 * n * n}\nproperty list uchar int vertex_indices\nend_header\n").encode())
    v = array.array("f")
    for y in range(n + 1):
        for x in range(n + 1):
            v.extend([x / n - 0.5, y / n - 0.5, 0.02 * math.sin(0.37 * x) * math.cos(0.23 * y)])
    f.write(v.tobytes())
    faces = bytearray()
    for y in range(n):
        for x in range(n):
            a = y * (n + 1) + x
            for t in ((a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)):
                faces += struct.pack("<B3i", 3, *t)
    f.write(faces)
PY
for grey in 0.6 0.5 0.6; do
  cat > "$work/grid$grey.json" <<JSON
{"image": {"width": 16, "height": 16},
 "camera": {"position": [0.1, -0.6, 0.9], "look_at": [0, 0, 0], "vfov_deg": 50},
 "lights": [{"type": "point", "position": [1, -1, 3], "color": [1, 1, 1]}],
 "materials": {"grey": {"diffuse": [$grey, 0.6, 0.6]}},
 "objects": [{"type": "mesh", "file": "grid.ply", "material": "grey"}]}
JSON
done
start_cluster "$build" "$nodes" --memory "$memory"
idle=()
for p in "${node_pids[@]}"; do idle+=("$(hwm "$p")"); done
echo "placement,slot,peak_over_idle_mb,resident_over_idle_mb"
placement=0
for grey in 0.6 0.5 0.6; do
  placement=$((placement + 1))
  "$build/bin/treeray" render "$work/grid$grey.json" -o "$work/o.pfm" --coordinator "$coord" > /dev/null
  k=0
  for p in "${node_pids[@]}"; do
    rss=$(awk '/VmRSS/ {print $2}' "/proc/$p/status")
    printf '%d,%d,%.1f,%.1f\n' "$placement" $((k + 1)) "$(echo "($(hwm "$p") - ${idle[k]}) / 1024" | bc -l)" \
      "$(echo "($rss - ${idle[k]}) / 1024" | bc -l)"
    k=$((k + 1))
  done
done
