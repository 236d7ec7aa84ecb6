#!/usr/bin/env bash
# Multi-host on one machine: the coordinator, each of 7 nodes and the CLI in
# its own network namespace, joined by veth pairs to a bridge that itself
# lives in a namespace, so the host's own network is never touched. The
# addresses (10.231.0.0/24) exist inside the namespaces only. Renders a
# scene across them and compares it with the embedded render; removes
# everything it made, also when it fails.
# Usage: multi_host_test.sh BIN_DIR REPO_ROOT   (exit 77 = skipped)
set -euo pipefail
bin="$(cd "$1" && pwd)"
root="$(cd "$2" && pwd)"
skip() { echo "multi_host_test: skipped: $*"; exit 77; }
[ "$(id -u)" -eq 0 ] || skip "needs root (CAP_NET_ADMIN) to create network namespaces"
command -v ip > /dev/null || skip "no 'ip' command (iproute2)"

tag="tr$$"
sw="${tag}-sw"
hosts=(c cli n1 n2 n3 n4 n5 n6 n7)
declare -A addr=([c]=10.231.0.1 [cli]=10.231.0.2)
for k in 1 2 3 4 5 6 7; do addr[n$k]="10.231.0.1$k"; done
work="$(mktemp -d)"
pids=()
names=()
made=()
# SIGTERM to every daemon; each must exit 0 within 10 s (then SIGKILL).
stop_all() {
  local clean=0 i
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for i in "${!pids[@]}"; do
    local p="${pids[$i]}" n=0
    while kill -0 "$p" 2>/dev/null && [ $n -lt 100 ]; do sleep 0.1; n=$((n + 1)); done
    if kill -0 "$p" 2>/dev/null; then
      echo "multi_host_test: ${names[$i]} ignored SIGTERM" >&2; kill -KILL "$p"; clean=1
    fi
    if ! wait "$p"; then echo "multi_host_test: ${names[$i]} exited non-zero:" >&2; tail -3 "$work/${names[$i]}.log" >&2; clean=1; fi
  done
  pids=()
  return $clean
}
cleanup() {
  stop_all || true
  for ns in "${made[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

ip netns add "$sw" 2>/dev/null || skip "cannot create network namespaces here"
made+=("$sw")
ip -n "$sw" link add br0 type bridge
ip -n "$sw" link set br0 up
i=0
for h in "${hosts[@]}"; do
  ns="${tag}-$h"
  ip netns add "$ns"
  made+=("$ns")
  # Both ends are made inside namespaces: nothing appears on the host.
  ip -n "$sw" link add "p$i" type veth peer name eth0 netns "$ns"
  ip -n "$sw" link set "p$i" master br0 up
  ip -n "$ns" addr add "${addr[$h]}/24" dev eth0
  ip -n "$ns" link set eth0 up
  ip -n "$ns" link set lo up
  i=$((i + 1))
done
run_in() { local h="$1"; shift; ip netns exec "${tag}-$h" "$@"; }
# A daemon in host H's namespace, logging to $work/NAME.log. Started here,
# not in a subshell, so that $! is the daemon itself.
spawn_in() {
  local name="$1" h="$2"; shift 2
  ip netns exec "${tag}-$h" "$@" 2> "$work/$name.log" &
  pids+=($!)
  names+=("$name")
}
await() {  # FILE PATTERN, within 20 s
  for _ in $(seq 200); do grep -q "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  echo "multi_host_test: no '$2' in $1:" >&2; cat "$1" >&2; return 1
}

coord="${addr[c]}:7100"
spawn_in coordinator c "$bin/treeray-coordinator" --listen "$coord" --nodes 7
await "$work/coordinator.log" "ready on"
for k in 1 2 3 4 5 6 7; do
  spawn_in "node$k" "n$k" "$bin/treeray-node" --listen "${addr[n$k]}:7000" --coordinator "$coord" --slot "$k" --threads 1
done
for k in 1 2 3 4 5 6 7; do await "$work/node$k.log" "ready at ${addr[n$k]}:7000"; done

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
