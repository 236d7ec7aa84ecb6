#!/usr/bin/env bash
# Latency hidden: the same frame on the multi-host namespace cluster
# (deploy/netns/netns_lib.sh: coordinator, 7 nodes and the CLI each in a
# network namespace), with every host's link unshaped and shaped in turn,
# ROUNDS rounds alternating: `netem delay 0.5ms rate 1gbit` where the
# kernel has netem, else `tbf rate 1gbit` (rate only; the bench says which).
# Writes results/netns.csv (every run: frame and trace seconds, peak
# packets in flight, bytes per second on the busiest link) and prints the
# shaped / unshaped trace-time ratio of the medians. Needs root.
# Usage: tests/bench/run_netns.sh [BUILD_DIR] [ROUNDS] [SCENE] [WIDTHxHEIGHT]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
bin="$(cd "${1:-$root/build}/bin" && pwd)"
rounds="${2:-3}"
scene="${3:-$root/scenes/bunny.json}"
size="${4:-1280x960}"
out="$here/results"
mkdir -p "$out"
work="$(mktemp -d)"
source "$root/deploy/netns/netns_lib.sh"
netns_make
netns_start_cluster

# Which shaping this kernel offers.
shaped=(netem delay 0.5ms rate 1gbit)
if ! tc -n "${tag}-c" qdisc add dev eth0 root "${shaped[@]}" 2>/dev/null; then
  shaped=(tbf rate 1gbit burst 256kb latency 50ms)
  tc -n "${tag}-c" qdisc add dev eth0 root "${shaped[@]}" || skip "no netem or tbf qdisc"
  echo "run_netns: no netem in this kernel: links shaped by rate only (${shaped[*]}), no delay"
fi
netns_shape

csv="$out/netns.csv"
echo "round,links,wall_s,trace_s,peak_in_flight,busiest_link_mbytes_s,modelled_speedup" > "$csv"
render() {  # ROUND LINKS
  run_in cli "$bin/treeray" render "$scene" -o "$work/image.pfm" --spp 4 --coordinator "$coord" \
    --width "${size%x*}" --height "${size#*x}" \
    --stats "$work/stats.json" > /dev/null
  python3 - "$1" "$2" "$work/stats.json" >> "$csv" <<'PY'
import json, sys
rnd, links, path = sys.argv[1:]
j = json.load(open(path))
t = max(j["seconds"]["trace"], 1e-9)
busiest = max([(l["ray_bytes"] + l["return_bytes"]) / t for l in j["links"]] or [0])
print(f"{rnd},{links},{j['seconds']['wall']:.3f},{j['seconds']['trace']:.3f},{j['peak_in_flight']},"
      f"{busiest / 1e6:.1f},{j['modelled_speedup']:.2f}")
PY
  # Shaping moves no pixel.
  if [ -f "$work/first.pfm" ]; then
    cmp -s "$work/image.pfm" "$work/first.pfm" || { echo "run_netns: the image changed ($2)" >&2; exit 1; }
  else
    cp "$work/image.pfm" "$work/first.pfm"
  fi
}
render 0 warmup
for rnd in $(seq "$rounds"); do
  netns_shape
  render "$rnd" unshaped
  netns_shape "${shaped[@]}"
  render "$rnd" "${shaped[*]}"
done
netns_shape
python3 - "$csv" <<'PY'
import csv, statistics, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["round"] != "0"]
by = {}
for r in rows:
    by.setdefault(r["links"], []).append(r)
med = {k: statistics.median(float(r["trace_s"]) for r in v) for k, v in by.items()}
plain = med.pop("unshaped")
for k, v in med.items():
    peak = statistics.median(float(r["peak_in_flight"]) for r in by[k])
    link = statistics.median(float(r["busiest_link_mbytes_s"]) for r in by[k])
    print(f"run_netns: trace {v:.3f} s shaped ({k}) vs {plain:.3f} s unshaped: {v / plain:.2f}x; "
          f"peak in flight {peak:.0f} packets, busiest link {link:.1f} MB/s")
PY
stop_all
