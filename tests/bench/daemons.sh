# Sourced by the benchmarks that start daemons on 127.0.0.1: a scratch
# folder ($work), the daemons started ($pids, killed at exit), and
# `await FILE PATTERN` (the first line matching, within 60 s).
work="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT
await() {
  for _ in $(seq 600); do grep -m1 "$2" "$1" 2>/dev/null && return 0; sleep 0.1; done
  echo "no '$2' in $1" >&2; cat "$1" >&2; return 1
}
