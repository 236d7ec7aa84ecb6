#!/usr/bin/env bash
# Multi-host on one machine (deploy/netns/netns_lib.sh): the coordinator,
# each of 7 nodes and the CLI in its own network namespace. Renders a
# scene across them and compares it with the embedded render; removes
# everything it made, also when it fails.
# Usage: multi_host_test.sh BIN_DIR REPO_ROOT   (exit 77 = skipped)
set -euo pipefail
bin="$(cd "$1" && pwd)"
root="$(cd "$2" && pwd)"
work="$(mktemp -d)"
source "$root/deploy/netns/netns_lib.sh"
netns_make
netns_start_cluster --threads 1

scene="$root/scenes/bunny.json"
run_in cli "$bin/treeray" render "$scene" -o "$work/remote.pfm" --width 160 --height 120 --coordinator "$coord" \
  --mode return
run_in cli "$bin/treeray" status --coordinator "$coord" | tee "$work/status.txt"
[ "$(grep -c ' ok$' "$work/status.txt")" -eq 7 ] || { echo "multi_host_test: not every slot healthy" >&2; exit 1; }
"$bin/treeray" render "$scene" -o "$work/local.pfm" --width 160 --height 120 > /dev/null

python3 - "$work/remote.pfm" "$work/local.pfm" <<'PY'
import struct, sys
def pfm(path):
    data = open(path, "rb").read()
    parts = data.split(b"\n", 3)
    w, h = map(int, parts[1].split())
    scale = float(parts[2])
    fmt = "<" if scale < 0 else ">"
    return w, h, struct.unpack(f"{fmt}{w * h * 3}f", parts[3][: w * h * 12])
a, b = pfm(sys.argv[1]), pfm(sys.argv[2])
assert a[:2] == b[:2], f"sizes differ: {a[:2]} vs {b[:2]}"
worst = max(abs(x - y) for x, y in zip(a[2], b[2]))
print(f"multi_host_test: {a[0]}x{a[1]} across 9 namespaces vs embedded: max abs difference {worst:.3g}")
sys.exit(0 if worst <= 1e-5 else 1)
PY
stop_all || { echo "multi_host_test: a daemon did not stop cleanly" >&2; exit 1; }
echo "multi_host_test: ok"
