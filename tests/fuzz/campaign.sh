#!/usr/bin/env bash
# Fuzzes NAME until it has used CPU_MINUTES of CPU (user + sys, measured by
# bash's `times` around each 10-minute round), growing the kept campaign
# corpus build-fuzz/campaign/NAME from the seed corpus. Every round appends
# to build-fuzz/campaign/NAME.log; a crash stops the campaign and fails it.
#   tests/fuzz/campaign.sh NAME CPU_MINUTES   (after tests/fuzz/run.sh built the targets)
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
name="$1"
want_s=$(( $2 * 60 ))
build="$root/build-fuzz"
[ -x "$build/bin/fuzz_$name" ] || { echo "campaign: build-fuzz/bin/fuzz_$name missing (run tests/fuzz/run.sh 1 $name)" >&2; exit 1; }
mkdir -p "$build/campaign/$name" "$build/findings/$name"
log="$build/campaign/$name.log"
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
used_s=0
round=0
while [ "$used_s" -lt "$want_s" ]; do
  round=$((round + 1))
  # CPU of finished children, in clock ticks, before and after the round.
  before=$(awk '{print $16 + $17}' /proc/$$/stat)
  status=0
  "$build/bin/fuzz_$name" -max_total_time=600 -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="$build/findings/$name/" "$build/campaign/$name" "$root/tests/fuzz/corpus/$name" \
    >> "$log" 2>&1 || status=$?
  after=$(awk '{print $16 + $17}' /proc/$$/stat)
  used_s=$(( used_s + (after - before) / $(getconf CLK_TCK) ))
  runs=$(grep -E "Done [0-9]+ runs" "$log" | tail -1 || true)
  echo "$(date -u +%H:%M:%S) fuzz_$name round $round: ${used_s} CPU-s total; $runs"
  [ "$status" -eq 0 ] || { echo "fuzz_$name: FOUND A CRASH (status $status; input in $build/findings/$name/)"; exit 1; }
done
echo "fuzz_$name: clean after $(( used_s / 60 )) CPU-min"
