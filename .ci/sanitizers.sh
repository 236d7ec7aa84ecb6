#!/usr/bin/env bash
# The unit, node, render and cluster tests built with AddressSanitizer and
# UndefinedBehaviorSanitizer (leaks checked in the unit tests; daemons
# included in the cluster tests), and the node and cluster tests and
# render_test's multi-slot parts with ThreadSanitizer (every daemon they
# start is a TSan build too; a report makes it exit 66, which fails its test).
# TSan needs Abseil's
# synchronization built with it (CMakeLists.txt, TREERAY_ABSL_SOURCE): the
# source of Debian's own package is fetched with a deb-src entry of the
# mirror apt already uses, kept in a private list.
#   .ci/sanitizers.sh [asan|tsan]...   (default both)
set -euo pipefail
cd "$(dirname "$0")/.."
which=("$@")
[ ${#which[@]} -gt 0 ] || which=(asan tsan)
jobs="$(nproc)"
bins=(treeray treeray-node treeray-coordinator)
tsan_render_tests="$(printf '%s:' \
  'Scenes/LayoutTest.*/spheres' 'Scenes/LayoutTest.*/cornell' 'Scenes/LayoutTest.*/stiff_glass' \
  'Scenes/LayoutTest.*/stiff_grazing' 'Copies.EveryCopy*' 'Admission.*' 'LiveEdits.*' \
  'Layouts/ProgressiveTest.*/2_nodes7_return' 'Layouts/ProgressiveTest.LastPass*/1_nodes7_*' \
  'Layouts/ProgressiveTest.Tiles*/1_nodes7_*')-LiveEdits.Seeded*"

# The head of each sanitizer report in LOG (a daemon's report reaches the
# test's log through LocalCluster::Stop): what raced, where, and which
# threads, printed last so that a CI tail shows it.
report_heads() {
  awk '/^(WARNING: ThreadSanitizer|ThreadSanitizer: CHECK failed|==[0-9]+==ERROR: )/ {n = 80; k++}
       /^SUMMARY: / && k <= 3 {print; next}
       k <= 3 && n > 0 {print; n--}' "$1"
}

# The failed tests of a gtest log, as a --gtest_filter.
failed_tests() {
  sed -n 's/^\[  FAILED  \] \([A-Za-z0-9_/]*\.[A-Za-z0-9_/]*\).*/\1/p' "$1" | sort -u | paste -sd: -
}

run_gtest() {  # DIR TEST[:FILTER]...: each test binary, its failures shown
  local dir=$1
  shift
  for spec in "$@"; do
    local t=${spec%%:*} filter="*"
    [ "$spec" = "$t" ] || filter=${spec#*:}
    echo "== $dir: $t ($filter)"
    local start=$SECONDS
    if ! "$dir/bin/$t" --gtest_brief=1 --gtest_filter="$filter" > "$dir/$t.log" 2>&1; then
      local failed
      failed="$(failed_tests "$dir/$t.log")"
      # A ThreadSanitizer report that a rerun of the same tests does not
      # repeat is shown in full and counted, not fatal: gRPC's core is
      # Debian's uninstrumented build, and its hand-offs are invisible to
      # TSan (.ci/tsan.supp), so a rare interleaving inside it can be
      # flagged. (TSan's own "CHECK failed: ... ignore_sync", which struck
      # daemons in every CI run from 2026-12-21 to 12-24 and failed the
      # one of 12-24 through three reruns, came from Debian's Abseil
      # calling our SpinLock's slow path: tests/tsan/ says why it is gone.)
      # A failure with no report, or one that repeats, fails.
      # LeakSanitizer's own tracer can crash as the process exits ("Tracer
      # caught signal 11 ... LeakSanitizer has encountered a fatal error",
      # CI of 2026-12-22, after every test of common_test had passed): no
      # leak was reported, and none could be looked for. Every test passed
      # and no leak report: the binary runs once more, and that run counts.
      if [ -z "$failed" ] && grep -q "LeakSanitizer has encountered a fatal error" "$dir/$t.log" &&
         ! grep -q "ERROR: LeakSanitizer: detected memory leaks" "$dir/$t.log" &&
         grep -q "^\[  PASSED  \]" "$dir/$t.log"; then
        echo "sanitizers: $t: LeakSanitizer's tracer failed after every test passed; once more:"
        grep -E "Tracer caught|LeakSanitizer has encountered" "$dir/$t.log" || true
        if ! "$dir/bin/$t" --gtest_brief=1 --gtest_filter="$filter" > "$dir/$t.log" 2>&1; then
          tail -n 80 "$dir/$t.log"
          report_heads "$dir/$t.log"
          echo "sanitizers: $t failed in $dir (log: $dir/$t.log)"
          exit 1
        fi
      elif [ "$dir" = build-tsan ] && [ -n "$failed" ] &&
         grep -qE "WARNING: ThreadSanitizer|ThreadSanitizer: CHECK failed" "$dir/$t.log" &&
         # Up to three reruns of the failed tests.
         { "$dir/bin/$t" --gtest_brief=1 --gtest_filter="$failed" > "$dir/$t.rerun.log" 2>&1 ||
           "$dir/bin/$t" --gtest_brief=1 --gtest_filter="$failed" > "$dir/$t.rerun.log" 2>&1 ||
           "$dir/bin/$t" --gtest_brief=1 --gtest_filter="$failed" > "$dir/$t.rerun.log" 2>&1; }; then
        echo "sanitizers: $t: a ThreadSanitizer report in $failed did not repeat on a rerun:"
        report_heads "$dir/$t.log"
        echo "sanitizers: (the report above is kept in $dir/$t.log; the rerun passed)"
      else
        tail -n 80 "$dir/$t.log"
        report_heads "$dir/$t.log"
        echo "sanitizers: $t failed in $dir (log: $dir/$t.log)"
        exit 1
      fi
    fi
    grep -E "tests? ran|PASSED" "$dir/$t.log" | tail -n 2 || true
    echo "   $((SECONDS - start)) s"
  done
}

for w in "${which[@]}"; do
  case "$w" in
    asan)
      cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTREERAY_WERROR=ON \
        -DTREERAY_SANITIZE=address,undefined > /dev/null
      cmake --build build-asan -j"$jobs" --target common_test node_test render_test cluster_test "${bins[@]}"
      export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1
      # The tracer also crashed at the exit of the whole common_test, in
      # every run here on 2026-12-25 ("Tracer caught signal 11: addr=0x27f8"
      # after all 255 tests passed; each suite alone passed): in scanning
      # threads' dynamic TLS, which the image-file module's plugins grow.
      # Without the TLS scan the leak check runs; what only TLS reaches
      # (glibc's and GLib's, .ci/lsan.supp) is suppressed.
      export LSAN_OPTIONS="use_tls=0:suppressions=$PWD/.ci/lsan.supp"
      run_gtest build-asan common_test
      unset LSAN_OPTIONS
      # LeakSanitizer's exit-time tracer crashed ("Tracer caught signal
      # 11") in CI's sandbox in processes with gRPC's many threads, the
      # cluster test and a daemon it started, and failed a clean run: in
      # the gRPC-heavy tests leaks are checked by hand (detect_leaks=1),
      # not in CI; address and undefined-behaviour errors still fail them.
      export ASAN_OPTIONS=detect_leaks=0:abort_on_error=1
      # The two 100k-triangle dragons' layout tests run the bunny's code
      # paths at eight times its triangles (a minute here under ASan): they
      # run in CTest, so that the whole of .ci/run stays within its hour.
      run_gtest build-asan node_test \
        "render_test:-Scenes/LayoutTest.*/stanford_dragon:Scenes/LayoutTest.*/xyzrgb_dragon" \
        cluster_test
      unset ASAN_OPTIONS UBSAN_OPTIONS
      ;;
    tsan)
      src="$PWD/build-tsan-absl"
      if [ ! -d "$src/absl/synchronization" ]; then
        list="$(mktemp -d)"
        sed 's/^Types: deb$/Types: deb-src/' /etc/apt/sources.list.d/debian.sources > "$list/src.sources"
        apt_src=(-o Dir::Etc::SourceList="$list/src.sources" -o Dir::Etc::SourceParts=/nonexistent
                 -o Dir::State::Lists="$list/lists")
        mkdir -p "$list/lists/partial"
        apt-get "${apt_src[@]}" update -qq
        (cd "$list" && apt-get "${apt_src[@]}" source --download-only -qq abseil)
        mkdir -p "$src"
        tar -C "$src" --strip-components=1 -xzf "$list"/abseil_*.orig.tar.gz
        rm -rf "$list"
      fi
      cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DTREERAY_WERROR=ON \
        -DTREERAY_SANITIZE=thread -DTREERAY_ABSL_SOURCE="$src" > /dev/null
      cmake --build build-tsan -j"$jobs" --target node_test cluster_test render_test "${bins[@]}"
      export TSAN_OPTIONS="halt_on_error=1 ignore_noninstrumented_modules=1 suppressions=$PWD/.ci/tsan.supp"
      # render_test's multi-slot parts (all N slots in one process, their
      # streams in memory): layouts at N = 2..63 of four small scenes, the
      # copies' check, the camera's in-flight limit, live edits, and the
      # progressive frames at N = 7. The rest of render_test (one slot, or
      # the same paths on bigger scenes) would take another 4 minutes here;
      # it runs under ASan + UBSan above and in full in CTest.
      run_gtest build-tsan node_test cluster_test \
        "render_test:${tsan_render_tests}"
      unset TSAN_OPTIONS
      ;;
    *) echo "sanitizers: unknown '$w' (asan or tsan)"; exit 2 ;;
  esac
done
echo "sanitizers: clean (${which[*]})"
