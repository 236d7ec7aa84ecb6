#!/usr/bin/env bash
# Soak: a coordinator, 7 nodes and 2 spares on 127.0.0.1, FRAMES frames
# (default 100) of mixed scenes and modes; every few frames a random node
# is SIGKILLed while its frame runs, and started again without --slot (a
# spare, as an autoscaler would). Every frame must complete and equal its
# embedded render byte for byte (PFM), and no daemon that lives through the
# run may grow in memory. Figures: tests/bench/results/soak.csv (one row
# per frame) and soak.md; bounded in frames and time, loopback only.
#   tests/soak/run.sh BUILD_DIR [FRAMES]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
build="$(cd "${1:-$root/build}" && pwd)"
frames="${2:-100}"
bin="$build/bin"
out="$root/tests/bench/results"
mkdir -p "$out"
work="$(mktemp -d /tmp/treeray-soak.XXXXXX)"
deadline=$(( $(date +%s) + 1800 ))  # the whole soak, at most
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2> /dev/null || true; done
  sleep 1
  for p in "${pids[@]}"; do kill -KILL "$p" 2> /dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT
say() { echo "[soak +$(( $(date +%s) - started ))s] $*"; }
started=$(date +%s)

await_line() {  # FILE MARKER SECONDS: prints the first line holding MARKER
  local until=$(( $(date +%s) + $3 ))
  while [ "$(date +%s)" -le "$until" ]; do
    if grep -q -- "$2" "$1" 2> /dev/null; then grep -m1 -- "$2" "$1"; return 0; fi
    sleep 0.05
  done
  echo "soak: no '$2' in $1 within $3 s" >&2; cat "$1" >&2; return 1
}

"$bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes 7 > "$work/coordinator.log" 2>&1 &
coord_pid=$!
pids+=("$coord_pid")
line=$(await_line "$work/coordinator.log" "ready on " 10)
coordinator=$(echo "$line" | sed -E 's/.*ready on ([^,]+),.*/\1/')

# Node number i (1..9): its pid and log; 1-7 ask for their slot, 8-9 none.
declare -A node_pid node_log starts
start_node() {  # I [SLOT]
  local i=$1 slot=${2:-0}
  starts[$i]=$(( ${starts[$i]:-0} + 1 ))
  node_log[$i]="$work/node$i-${starts[$i]}.log"
  local args=(--listen 127.0.0.1:0 --coordinator "$coordinator" --threads 1)
  [ "$slot" -gt 0 ] && args+=(--slot "$slot")
  "$bin/treeray-node" "${args[@]}" > "${node_log[$i]}" 2>&1 &
  node_pid[$i]=$!
  pids+=("${node_pid[$i]}")
  await_line "${node_log[$i]}" " ready at " 10 > /dev/null
}
for i in $(seq 1 7); do start_node "$i" "$i"; done
for i in 8 9; do start_node "$i"; done
say "cluster up at $coordinator: 7 nodes, 2 spares"

rss_kb() { awk '/^VmRSS/ {print $2}' "/proc/$1/status" 2> /dev/null || echo 0; }

scenes=(cornell.json spheres.json bunny.json cornell-obj.json stiff-glass.json)
modes=(accumulate return)
size="--width 160 --height 120 --spp 2"
# The embedded references, once per scene and mode.
for s in "${scenes[@]}"; do
  for m in "${modes[@]}"; do
    timeout 300 "$bin/treeray" render "$root/scenes/$s" $size --mode "$m" -o "$work/ref_${s%.json}_$m.pfm" > /dev/null 2>&1
  done
done
say "embedded references rendered"

csv="$out/soak.csv"
echo "frame,scene,mode,seconds,killed_node,events,recovery_seconds,identical,coordinator_rss_kb" > "$csv"
RANDOM=20261217
kills=0 recoveries=0 failures=0 next_kill=$(( 2 + RANDOM % 3 ))
declare -A rss_first rss_mid rss_end
survivors_check_frame=10
mid_frame=$(( frames / 2 ))
for f in $(seq 1 "$frames"); do
  [ "$(date +%s)" -lt "$deadline" ] || { echo "soak: out of time at frame $f"; failures=$((failures + 1)); break; }
  s=${scenes[$(( RANDOM % ${#scenes[@]} ))]}
  m=${modes[$(( RANDOM % 2 ))]}
  # The memory probe: the same frame at frame 10 and after the last.
  if [ "$f" -eq "$survivors_check_frame" ] || [ "$f" -eq "$mid_frame" ] || [ "$f" -eq "$frames" ]; then
    s=bunny.json m=accumulate
  fi
  t0=$(date +%s.%N)
  timeout 180 "$bin/treeray" render "$root/scenes/$s" $size --mode "$m" -o "$work/frame.pfm" \
    --wait-for-node 30s --coordinator "$coordinator" > "$work/render.log" 2>&1 &
  render_pid=$!
  victim=""
  # No kill on a memory probe's frame: it moves to the next.
  if [ "$f" -eq "$next_kill" ] && { [ "$f" -eq "$survivors_check_frame" ] || [ "$f" -eq "$mid_frame" ]; }; then
    next_kill=$(( f + 1 ))
  fi
  if [ "$f" -eq "$next_kill" ] && [ "$f" -ne "$survivors_check_frame" ] && [ "$f" -ne "$mid_frame" ] &&
     [ "$f" -ne "$frames" ]; then
    # A node that is running, killed once the frame is under way.
    alive=()
    # Nodes 6 and 7 (two leaves) are never killed: their memory is
    # measured over the whole run.
    for i in "${!node_pid[@]}"; do
      [ "$i" -eq 6 ] || [ "$i" -eq 7 ] || ! kill -0 "${node_pid[$i]}" 2> /dev/null || alive+=("$i")
    done
    victim=${alive[$(( RANDOM % ${#alive[@]} ))]}
    sleep "0.$(( 10 + RANDOM % 40 ))"
    kill -KILL "${node_pid[$victim]}" 2> /dev/null || true
    kills=$((kills + 1))
    next_kill=$(( f + 2 + RANDOM % 4 ))
  fi
  rc=0
  wait "$render_pid" || rc=$?
  seconds=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.3f", b - a }')
  events=$(grep -o "slot [0-9]* lost at .*" "$work/render.log" | tr '\n' ';' | tr ',' ' ' || true)
  recovery=$(grep -o "lost at .* in [0-9.]* s" "$work/render.log" | sed -E 's/.* in ([0-9.]+) s/\1/' |
    awk '{ s += $1; n++ } END { if (n) printf "%.2f", s }' || true)
  [ -n "$events" ] && recoveries=$(( recoveries + $(grep -c "lost at" "$work/render.log") ))
  identical=no
  if [ "$rc" -eq 0 ] && cmp -s "$work/frame.pfm" "$work/ref_${s%.json}_$m.pfm"; then identical=yes; fi
  if [ "$identical" != yes ]; then
    failures=$((failures + 1))
    echo "soak: frame $f ($s, $m) exit $rc, identical $identical:"; cat "$work/render.log"
  fi
  echo "$f,$s,$m,$seconds,${victim:-},${events:-},${recovery:-},$identical,$(rss_kb "$coord_pid")" >> "$csv"
  # The killed node comes back as a spare (no --slot), on a new port.
  if [ -n "$victim" ]; then start_node "$victim"; fi
  if [ "$f" -eq "$survivors_check_frame" ]; then
    rss_first[c]=$(rss_kb "$coord_pid")
    for i in "${!node_pid[@]}"; do rss_first[$i.${starts[$i]}]=$(rss_kb "${node_pid[$i]}"); done
  fi
  if [ "$f" -eq "$mid_frame" ]; then
    rss_mid[c]=$(rss_kb "$coord_pid")
    for i in "${!node_pid[@]}"; do rss_mid[$i.${starts[$i]}]=$(rss_kb "${node_pid[$i]}"); done
  fi
  if [ "$f" -eq "$frames" ]; then
    rss_end[c]=$(rss_kb "$coord_pid")
    for i in "${!node_pid[@]}"; do rss_end[$i.${starts[$i]}]=$(rss_kb "${node_pid[$i]}"); done
  fi
  [ $(( f % 10 )) -eq 0 ] && say "frame $f: $kills kills, $recoveries recoveries, $failures failures"
done

# Memory of the daemons alive since frame 10 (the same process), then and now.
growth_fail=0
mem_rows=""
check_growth() {  # NAME AT_10_KB AT_MID_KB AT_END_KB
  local grown=$(( $4 - $3 ))
  mem_rows+="| $1 | $(( $2 / 1024 )) | $(( $3 / 1024 )) | $(( $4 / 1024 )) | $(( grown / 1024 )) |"$'\n'
  # Growth over the second half beyond 16 MiB and a quarter of the size is
  # a leak here (the first frames fill pools and caches).
  if [ "$grown" -gt 16384 ] && [ "$grown" -gt $(( $3 / 4 )) ]; then growth_fail=1; fi
}
check_growth coordinator "${rss_first[c]}" "${rss_mid[c]:-0}" "${rss_end[c]:-0}"
for i in $(printf '%s\n' "${!node_pid[@]}" | sort -n); do
  key="$i.${starts[$i]}"
  if [ -n "${rss_first[$key]:-}" ] && [ -n "${rss_mid[$key]:-}" ] && [ -n "${rss_end[$key]:-}" ]; then
    check_growth "node $i (never restarted)" "${rss_first[$key]}" "${rss_mid[$key]}" "${rss_end[$key]}"
  fi
done

# Every daemon still running stops cleanly on SIGTERM (under ASan that
# includes LeakSanitizer's check at exit).
exit_fail=0
for p in "$coord_pid" "${node_pid[@]}"; do
  kill -0 "$p" 2> /dev/null || continue
  kill -TERM "$p"
  rc=0
  timeout 30 tail --pid="$p" -f /dev/null || true
  wait "$p" 2> /dev/null || rc=$?
  if [ "$rc" -ne 0 ]; then
    exit_fail=1
    echo "soak: daemon pid $p exited $rc on SIGTERM"
    for l in "$work"/coordinator.log "$work"/node*.log; do grep -q "ERROR: LeakSanitizer\|ERROR: AddressSanitizer" "$l" && tail -40 "$l" || true; done
  fi
done
mean_max=$(awk -F, 'NR > 1 && $7 != "" { n++; s += $7; if ($7 > m) m = $7 } END { if (n) printf "%.2f %.2f", s / n, m; else print "- -" }' "$csv")
frame_mean=$(awk -F, 'NR > 1 && $5 == "" { n++; s += $4 } END { if (n) printf "%.2f", s / n }' "$csv")
done_frames=$(( $(wc -l < "$csv") - 1 ))
{
  echo "# Soak ($(date -u +%Y-%m-%d), $(nproc) cores): $done_frames frames, 7 nodes + 2 spares on 127.0.0.1"
  echo
  echo "| frames | kills | recoveries | failed frames | mean / max recovery (s) | mean undisturbed frame (s) |"
  echo "|---:|---:|---:|---:|---:|---:|"
  echo "| $done_frames | $kills | $recoveries | $failures | ${mean_max% *} / ${mean_max#* } | $frame_mean |"
  echo
  echo "Resident memory (MiB) after the same frame (bunny, accumulate) at frames $survivors_check_frame, $mid_frame and $frames, of"
  echo "the coordinator and of every node process alive for all three (nodes 6 and 7 are never killed);"
  echo "growth over the second half:"
  echo
  echo "| daemon | frame $survivors_check_frame | frame $mid_frame | frame $frames | growth |"
  echo "|---|---:|---:|---:|---:|"
  printf "%s" "$mem_rows"

} > "$out/soak.md"
cat "$out/soak.md"
[ "$failures" -eq 0 ] || { echo "soak: FAILED: $failures frames"; exit 1; }
[ "$growth_fail" -eq 0 ] || { echo "soak: FAILED: a daemon's memory grew"; exit 1; }
[ "$exit_fail" -eq 0 ] || { echo "soak: FAILED: a daemon did not stop cleanly"; exit 1; }
echo "soak: passed"
