# Sourced by the bench scripts that run on the 1M-triangle displaced mesh.
# bench_mesh WORK_DIR [gen_displaced.py ARGS...] prints the scene JSON to
# use: $MESH when it is set, else a mesh generated into WORK_DIR.
bench_mesh() {
  if [ -n "${MESH:-}" ]; then
    echo "$MESH"
    return
  fi
  local work="$1"
  shift
  python3 "$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)/scenes/gen_displaced.py" \
    "$work/displaced-1m.ply" "$@" > /dev/null
  echo "$work/displaced-1m.json"
}
