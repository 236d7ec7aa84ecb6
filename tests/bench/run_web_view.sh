#!/usr/bin/env bash
# The web view against real daemons (issue 15): a coordinator with --http,
# N treeray-node daemons with --metrics on 127.0.0.1, a progressive render
# of a scene, then headless Chromium's screenshot of the page and one
# scrape of each /metrics. Writes results/web_view.png,
# results/metrics_coordinator.txt and results/metrics_node1.txt.
# Usage: tests/bench/run_web_view.sh [BUILD_DIR] [NODES] [SCENE]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
nodes="${2:-15}"
scene="${3:-$root/scenes/bunny.json}"
out="$here/results"
source "$here/daemons.sh"
browser="$(command -v chromium || command -v chromium-browser || true)"
[ -n "$browser" ] || { echo "run_web_view: chromium is not installed (apt-get install chromium)" >&2; exit 77; }
"$build/bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes "$nodes" --http 127.0.0.1:0 2> "$work/coordinator.log" & pids+=($!)
coord=$(await "$work/coordinator.log" "ready on" | sed -E 's/.*ready on ([0-9.:]+),.*/\1/')
http=$(grep -m1 "web view at" "$work/coordinator.log" | sed -E 's|.*http://([0-9.:]+)/.*|\1|')
for k in $(seq "$nodes"); do
  "$build/bin/treeray-node" --listen 127.0.0.1:0 --coordinator "$coord" --slot "$k" --metrics 127.0.0.1:0 \
    2> "$work/node$k.log" & pids+=($!)
done
for k in $(seq "$nodes"); do await "$work/node$k.log" "ready at" > /dev/null; done
"$build/bin/treeray" render "$scene" -o "$work/frame.png" --width 320 --height 240 --spp 8 --passes 4 --coordinator "$coord"
flags="--headless --no-sandbox --disable-gpu --disable-dev-shm-usage --no-first-run --user-data-dir=$work/profile"
"$browser" $flags --virtual-time-budget=4000 --window-size=1600,1000 --screenshot="$out/web_view.png" "http://$http/" 2> /dev/null
python3 - "$http" "$(grep -m1 'metrics at' "$work/node1.log" | sed -E 's|.*http://([0-9.:]+)/.*|\1|')" "$out" <<'PY'
import sys, urllib.request
coord, node, out = sys.argv[1:4]
for name, at in (("coordinator", coord), ("node1", node)):
    text = urllib.request.urlopen(f"http://{at}/metrics", timeout=10).read().decode()
    open(f"{out}/metrics_{name}.txt", "w").write(text)
    print(f"{name}: {sum(1 for l in text.splitlines() if l and not l.startswith('#'))} samples")
PY
echo "wrote $out/web_view.png"
