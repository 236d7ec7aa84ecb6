# Multi-host on one machine, for deploy/netns/multi_host_test.sh and
# tests/bench/run_netns.sh (sourced): the coordinator, each of 7 nodes and
# the CLI in its own network namespace, joined by veth pairs to a bridge
# that itself lives in a namespace, so the host's own network is never
# touched. The addresses (10.231.0.0/24) exist inside the namespaces only.
# `netns_cleanup` (set as the EXIT trap by netns_make) removes everything.
# Callers set `bin` (the daemons' folder) and `work` (a scratch folder).

skip() { echo "netns: skipped: $*"; exit 77; }
tag="tr$$"
sw="${tag}-sw"
hosts=(c cli n1 n2 n3 n4 n5 n6 n7)
declare -A addr=([c]=10.231.0.1 [cli]=10.231.0.2)
for k in 1 2 3 4 5 6 7; do addr[n$k]="10.231.0.1$k"; done
pids=()
names=()
made=()
coord="${addr[c]}:7100"

# SIGTERM to every daemon; each must exit 0 within 10 s (then SIGKILL).
stop_all() {
  local clean=0 i
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for i in "${!pids[@]}"; do
    local p="${pids[$i]}" n=0
    while kill -0 "$p" 2>/dev/null && [ $n -lt 100 ]; do sleep 0.1; n=$((n + 1)); done
    if kill -0 "$p" 2>/dev/null; then
      echo "netns: ${names[$i]} ignored SIGTERM" >&2; kill -KILL "$p"; clean=1
    fi
    if ! wait "$p"; then echo "netns: ${names[$i]} exited non-zero:" >&2; tail -3 "$work/${names[$i]}.log" >&2; clean=1; fi
  done
  pids=()
  return $clean
}
netns_cleanup() {
  stop_all || true
  for ns in "${made[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  rm -rf "$work"
}

# The namespaces, the bridge and one veth pair per host.
netns_make() {
  [ "$(id -u)" -eq 0 ] || skip "needs root (CAP_NET_ADMIN) to create network namespaces"
  command -v ip > /dev/null || skip "no 'ip' command (iproute2)"
  trap netns_cleanup EXIT
  ip netns add "$sw" 2>/dev/null || skip "cannot create network namespaces here"
  made+=("$sw")
  ip -n "$sw" link add br0 type bridge
  ip -n "$sw" link set br0 up
  local i=0 h ns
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
}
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
  echo "netns: no '$2' in $1:" >&2; cat "$1" >&2; return 1
}
# The coordinator and 7 nodes (node args after --), each in its namespace.
netns_start_cluster() {
  spawn_in coordinator c "$bin/treeray-coordinator" --listen "$coord" --nodes 7
  await "$work/coordinator.log" "ready on"
  local k
  for k in 1 2 3 4 5 6 7; do
    spawn_in "node$k" "n$k" "$bin/treeray-node" --listen "${addr[n$k]}:7000" --coordinator "$coord" --slot "$k" "$@"
  done
  for k in 1 2 3 4 5 6 7; do await "$work/node$k.log" "ready at ${addr[n$k]}:7000"; done
}
# Every host's link shaped by a root qdisc (`tc qdisc` arguments), or
# unshaped with none.
netns_shape() {
  local h
  for h in "${hosts[@]}"; do
    tc -n "${tag}-$h" qdisc del dev eth0 root 2>/dev/null || true
    [ $# -eq 0 ] || tc -n "${tag}-$h" qdisc add dev eth0 root "$@"
  done
}
