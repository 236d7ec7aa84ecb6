# Sourced by the benchmarks that start daemons on 127.0.0.1: a scratch
# folder ($work), the daemons started ($pids, killed at exit), and
# `await FILE PATTERN` (the first line matching, within 60 s), and a
# process's resident set now (`rss PID`), its peak (`hwm PID`, kB) and its
# CPU time (`cpu PID`, user + system, s); `start_cluster BUILD NODES
# [NODE ARGS...]` starts a coordinator and NODES nodes on 127.0.0.1 and
# waits for them: $coord (its address), $coord_pid, $node_pids.
work="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
await() {
  for _ in $(seq 600); do grep -m1 "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  echo "no '$2' in $1" >&2; cat "$1" >&2; return 1
}
rss() { awk '/VmRSS/ {print $2}' "/proc/$1/status"; }
hwm() { awk '/VmHWM/ {print $2}' "/proc/$1/status"; }
cpu() { awk -v t="$(getconf CLK_TCK)" '{printf "%.1f", ($14 + $15) / t}' "/proc/$1/stat"; }
start_cluster() {
  local build=$1 n=$2
  shift 2
  "$build/bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes "$n" 2> "$work/coordinator.log" & pids+=($!)
  coord_pid=$!
  coord=$(await "$work/coordinator.log" "ready on" | sed -E 's/.*ready on ([0-9.:]+),.*/\1/')
  node_pids=()
  for k in $(seq "$n"); do
    "$build/bin/treeray-node" --listen 127.0.0.1:0 --coordinator "$coord" --slot "$k" "$@" 2> "$work/node$k.log" & pids+=($!)
    node_pids+=($!)
  done
  for k in $(seq "$n"); do await "$work/node$k.log" "ready at" > /dev/null; done
}
