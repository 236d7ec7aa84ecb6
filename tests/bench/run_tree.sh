#!/usr/bin/env bash
# The interval tree's benchmarks: build time for 1e6 generated elements into
# 63 and 1023 slots (one core), balance against a median-split k-d
# partition for the shared and generated scenes at N = 7, 63, 255, and edit
# throughput on a 1e6-element tree. Usage: tests/bench/run_tree.sh [BUILD_DIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
out="$here/results"
mkdir -p "$out"
# One core, as the target asks.
taskset -c 0 "$build/bin/treeray_bench" tree "$out/tree" --elements 1000000 "$root"/scenes/*.json | tee "$out/tree.log"
echo "results in $out/tree_*.csv"
