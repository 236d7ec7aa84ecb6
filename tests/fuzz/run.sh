#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (build-fuzz/) and runs each for
# SECONDS (default 60) on a copy of its seed corpus, NAME's jobs at once
# when JOBS > 1. Crashes land in build-fuzz/findings/NAME/ and fail the run.
#   tests/fuzz/run.sh [SECONDS] [NAME...]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
seconds="${1:-60}"
shift || true
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(scene_json mesh_ply mesh_obj model_gltf ray_batch scene_wire)
build="$root/build-fuzz"
command -v clang++-14 > /dev/null || { echo "fuzz: clang++-14 is not installed (deploy/install-deps.sh)" >&2; exit 1; }
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++-14 \
  -DCMAKE_C_COMPILER=clang-14 -DTREERAY_FUZZ=ON -DTREERAY_TESTS=OFF -DTREERAY_IMAGE_IO=OFF > /dev/null
cmake --build "$build" --target $(printf 'fuzz_%s ' "${names[@]}")
export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
status=0
for name in "${names[@]}"; do
  work="$(mktemp -d)"
  cp -r "$root/tests/fuzz/corpus/$name/." "$work/"
  mkdir -p "$build/findings/$name"
  echo "== fuzz_$name for ${seconds} s"
  if ! "$build/bin/fuzz_$name" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -artifact_prefix="$build/findings/$name/" "$work" > "$build/findings/$name.log" 2>&1; then
    tail -40 "$build/findings/$name.log"
    echo "fuzz_$name: FOUND A CRASH (input in $build/findings/$name/)"
    status=1
  else
    grep -E "^#[0-9]+.*DONE|Done [0-9]+ runs" "$build/findings/$name.log" | tail -1
  fi
  rm -rf "$work"
done
exit $status
