#!/usr/bin/env bash
# Live edits at scale (issue 14): 1e6 generated spheres plus a moving mesh
# object of about 1e3 triangles, over N treeray-node daemons and a
# treeray-coordinator on 127.0.0.1. Measures, in one run:
#  - the full placement (the first frame's setup, from the upload's files)
#    and a frame with nothing to place;
#  - 20 moves of the mesh object: per edit the coordinator's seconds, the
#    elements passed between slots and the slots rebuilt, and the next
#    frame's setup: time from edit to next frame against the placement;
#  - 1,000 random moves of named spheres: edits per second, elements
#    passed per edit, and the tree's balance (max/mean elements per slot)
#    after them against a fresh placement of the same edited scene file;
#  - that the edited cluster's image equals the fresh placement's bit for
#    bit, and `treeray status --check` (every invariant on every node);
#  - resident memory of the coordinator and the nodes before and after.
# Writes results/edits.csv (one row per edit), results/edits_summary.csv
# and results/edits.md.
# Usage: tests/bench/run_edits.sh [BUILD_DIR] [NODES] [SPHERES] [RANDOM_EDITS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
build="${1:-$root/build}"
nodes="${2:-15}"
spheres="${3:-1000000}"
random_edits="${4:-1000}"
out="$here/results"
source "$here/daemons.sh"  # $work, $pids (killed at exit), await
mkdir -p "$out"
cli="$build/bin/treeray"

# The scene: spheres (every 1000th named q0, q1, ... for the random
# moves) and the mover, a displaced ball of 2 x 32 x 16 triangles.
python3 "$root/scenes/gen_spheres.py" --count "$spheres" --seed 7 -o "$work/raw.json"
python3 "$root/scenes/gen_displaced.py" "$work/mover.ply" --nu 32 --nv 16 > /dev/null
python3 - "$work" <<'PY'
import sys
work = sys.argv[1]
n = 0
with open(f"{work}/raw.json") as src, open(f"{work}/scene.json", "w") as dst:
    lines = src.read().split("\n")
    # The objects array ends with "  ]" then "}": the mover goes last.
    end = max(i for i, l in enumerate(lines) if l.strip() == "]")
    for i, line in enumerate(lines):
        if i < end and '"type": "sphere"' in line:
            if n % 1000 == 0:
                line = line.replace('"material"', f'"name": "q{n // 1000}", "material"', 1)
            n += 1
        if i == end - 1:
            line = line.rstrip(",") + ","
            dst.write(line + "\n")
            dst.write('    {"type": "mesh", "name": "mover", "file": "mover.ply", "material": "mirror", '
                      '"transform": [1.5, 0, 0, 0, 0, 1.5, 0, 5, 0, 0, 1.5, 0, 0, 0, 0, 1]}\n')
            continue
        dst.write(line + ("\n" if i + 1 < len(lines) else ""))
print(n, "spheres", file=sys.stderr)
PY

"$build/bin/treeray-coordinator" --listen 127.0.0.1:0 --nodes "$nodes" 2> "$work/coordinator.log" & pids+=($!)
coord_pid=$!
coord=$(await "$work/coordinator.log" "ready on" | sed -E 's/.*ready on ([0-9.:]+),.*/\1/')
node_pids=()
for k in $(seq "$nodes"); do
  "$build/bin/treeray-node" --listen 127.0.0.1:0 --coordinator "$coord" --slot "$k" 2> "$work/node$k.log" & pids+=($!)
  node_pids+=($!)
done
for k in $(seq "$nodes"); do await "$work/node$k.log" "ready at" > /dev/null; done
nodes_rss() { local s=0; for p in "${node_pids[@]}"; do s=$((s + $(rss "$p"))); done; echo $s; }
# What the nodes' allocators hold in use, together, kB (treeray status's heap column).
nodes_heap() { "$cli" status --coordinator "$coord" | awk '$1 ~ /^[0-9]+$/ && NF >= 9 {s += $8} END {printf "%d\n", s * 1024}'; }
frame="--width 160 --height 120 --spp 1"

"$cli" render "$work/scene.json" -o "$work/placed.pfm" --coordinator "$coord" $frame --stats "$work/placed.json" > /dev/null
"$cli" render -o "$work/again.pfm" --coordinator "$coord" $frame --stats "$work/again.json" > /dev/null
coord_rss_0=$(rss "$coord_pid"); nodes_rss_0=$(nodes_rss); nodes_heap_0=$(nodes_heap)

# The mover, back and forth (x +- 0.05 per edit).
mover_files=()
for i in $(seq 20); do
  dx=$([ $((i % 2)) -eq 1 ] && echo 0.05 || echo -0.05)
  echo "{\"edits\": [{\"op\": \"move\", \"name\": \"mover\", \"translate\": [$dx, 0, 0]}]}" > "$work/mover$i.json"
  mover_files+=("$work/mover$i.json")
done
start=$(date +%s.%N)
"$cli" edit --coordinator "$coord" "${mover_files[@]}" > "$work/mover.out"
mover_wall=$(echo "$(date +%s.%N) - $start" | bc)
"$cli" render -o "$work/after_mover.pfm" --coordinator "$coord" $frame --stats "$work/after_mover.json" > /dev/null
nodes_rss_m=$(nodes_rss)

# Random moves of the named spheres (seeded), and the same moves applied
# to the scene file for the fresh placement.
python3 - "$work" "$random_edits" "$spheres" <<'PY'
import random, sys
work, count, spheres = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = random.Random(11)
names = (spheres + 999) // 1000
moves = {}
with open(f"{work}/random.list", "w") as lst:
    for i in range(count):
        q = rng.randrange(names)
        t = [round(rng.uniform(-1, 1), 3) for _ in range(3)]
        moves.setdefault(q, []).append(t)
        path = f"{work}/r{i}.json"
        with open(path, "w") as f:
            f.write('{"edits": [{"op": "move", "name": "q%d", "translate": [%r, %r, %r]}]}\n' % (q, *t))
        lst.write(path + "\n")
import json
with open(f"{work}/moves.json", "w") as f:
    json.dump({str(k): v for k, v in moves.items()}, f)
PY
# In two halves, the nodes' memory read between them: growth that goes on
# is kept, growth that levels off is the allocators' working set.
half=$((random_edits / 2))
start=$(date +%s.%N)
head -n "$half" "$work/random.list" | xargs "$cli" edit --coordinator "$coord" > "$work/random.out"
half_wall=$(echo "$(date +%s.%N) - $start" | bc)
nodes_rss_h=$(nodes_rss); nodes_heap_h=$(nodes_heap)
start=$(date +%s.%N)
tail -n +"$((half + 1))" "$work/random.list" | xargs "$cli" edit --coordinator "$coord" >> "$work/random.out"
random_wall=$(echo "$(date +%s.%N) - $start + $half_wall" | bc)
coord_rss_1=$(rss "$coord_pid"); nodes_rss_1=$(nodes_rss); coord_hwm=$(hwm "$coord_pid"); nodes_heap_1=$(nodes_heap)
start=$(date +%s.%N)
"$cli" status --check --coordinator "$coord" > "$work/status_edited.txt"
check_wall=$(echo "$(date +%s.%N) - $start" | bc)
"$cli" render -o "$work/edited.pfm" --coordinator "$coord" $frame --stats "$work/edited.json" > /dev/null

# The edited scene file, written here by the same arithmetic (a sphere's
# centre plus each translation in turn; the mover's moves cancel to
# +0.05 -0.05 ... as its transform's translation), then placed fresh.
python3 - "$work" <<'PY'
import json, re, sys
work = sys.argv[1]
moves = json.load(open(f"{work}/moves.json"))
pat = re.compile(r'"center": \[([^\]]*)\], "radius": ([^,]*), "name": "q(\d+)"')
with open(f"{work}/scene.json") as src, open(f"{work}/edited_scene.json", "w") as dst:
    for line in src:
        m = pat.search(line)
        if m and m.group(3) in moves:
            c = [float(x) for x in m.group(1).split(",")]
            for t in moves[m.group(3)]:
                c = [c[0] + t[0], c[1] + t[1], c[2] + t[2]]
            line = line[:m.start(1)] + ", ".join(repr(x) for x in c) + line[m.end(1):]
        if '"name": "mover"' in line:
            x = 0.0
            for i in range(1, 21):
                x = x + (0.05 if i % 2 == 1 else -0.05)
            tx = 0.0
            for i in range(1, 21):
                tx = ((tx + 0.0) + 0.0) + (0.05 if i % 2 == 1 else -0.05)
            line = line.replace('"transform": [1.5, 0, 0, 0,', '"transform": [1.5, 0, 0, %r,' % tx, 1)
        dst.write(line)
PY
"$cli" render "$work/edited_scene.json" -o "$work/fresh.pfm" --coordinator "$coord" $frame --stats "$work/fresh.json" > /dev/null
"$cli" status --check --coordinator "$coord" > "$work/status_fresh.txt"

python3 - "$work" "$out" "$nodes" "$mover_wall" "$random_wall" "$check_wall" "$coord_rss_0" "$coord_rss_1" \
  "$nodes_rss_0" "$nodes_rss_1" "$coord_hwm" "$nodes_rss_m" "$nodes_rss_h" "$nodes_heap_0" "$nodes_heap_h" \
  "$nodes_heap_1" <<'PY'
import json, re, struct, sys, statistics as st
work, out, nodes = sys.argv[1], sys.argv[2], int(sys.argv[3])
mover_wall, random_wall, check_wall = map(float, sys.argv[4:7])
c0, c1, n0, n1, chwm, nm, nh, h0, hh, h1 = map(int, sys.argv[7:17])
def stats(name): return json.load(open(f"{work}/{name}.json"))
def pfm(path):
    with open(path, "rb") as f:
        f.readline(); f.readline(); scale = float(f.readline()); data = f.read()
    return struct.unpack(("<" if scale < 0 else ">") + "f" * (len(data) // 4), data)
line = re.compile(r"treeray: (\S+): \d+ operations, \d+ objects changed; (\d+) elements out, (\d+) in; "
                  r"(\d+) passed between slots; (\d+) slots rebuilt \((\d+) elements built\); (\d+) elements; ([0-9.]+) s")
rows = []
for kind in ("mover", "random"):
    for l in open(f"{work}/{kind}.out"):
        m = line.match(l)
        if m: rows.append((kind, int(m[2]), int(m[3]), int(m[4]), int(m[5]), int(m[6]), float(m[8]),
                           "placed again" in l))
def balance(path):
    counts = []
    for l in open(path):
        f = l.split()
        if len(f) >= 4 and f[0].isdigit() and f[3].isdigit() and ":" in f[2]: counts.append(int(f[3]))
    return max(counts) / (sum(counts) / len(counts)), counts
b_edit, counts_edit = balance(f"{work}/status_edited.txt")
b_fresh, counts_fresh = balance(f"{work}/status_fresh.txt")
placed, again, after, edited, fresh = (stats(n) for n in ("placed", "again", "after_mover", "edited", "fresh"))
diff = max(abs(a - b) for a, b in zip(pfm(f"{work}/edited.pfm"), pfm(f"{work}/fresh.pfm")))
mv = [r for r in rows if r[0] == "mover"]; rd = [r for r in rows if r[0] == "random"]
with open(f"{out}/edits.csv", "w") as f:
    f.write("kind,elements_out,elements_in,passed_between_slots,slots_rebuilt,elements_built,coordinator_seconds,"
            "placed_again\n")
    for r in rows: f.write(",".join(str(x) for x in r) + "\n")
place_s = placed["seconds"]["setup"]
mover_s = st.mean(r[6] for r in mv)
summary = {
    "elements": placed["elements"], "nodes": nodes,
    "placement_s": place_s, "frame_setup_without_placement_s": again["seconds"]["setup"],
    "trace_s": again["seconds"]["trace"],
    "mover_elements": mv[0][1], "mover_edit_s_mean": mover_s, "mover_edit_wall_s_per_edit": mover_wall / len(mv),
    "mover_passed_mean": st.mean(r[3] for r in mv), "mover_passed_max": max(r[3] for r in mv),
    "mover_rebuilt_mean": st.mean(r[4] for r in mv), "mover_built_mean": st.mean(r[5] for r in mv),
    "next_frame_setup_s": after["seconds"]["setup"],
    "edit_to_next_frame_over_placement": (mover_wall / len(mv) + after["seconds"]["setup"]) / place_s,
    "random_edits": len(rd), "random_edits_per_s": len(rd) / random_wall,
    "random_passed_mean": st.mean(r[3] for r in rd), "random_passed_max": max(r[3] for r in rd),
    "random_rebuilt_mean": st.mean(r[4] for r in rd), "random_built_mean": st.mean(r[5] for r in rd),
    "random_built_max": max(r[5] for r in rd), "placed_again": sum(r[7] for r in rows),
    "balance_after_edits": b_edit, "balance_fresh": b_fresh, "check_wall_s": check_wall,
    "edited_vs_fresh_max_abs_diff": diff,
    "coordinator_rss_mb_before": c0 / 1024, "coordinator_rss_mb_after": c1 / 1024, "coordinator_peak_mb": chwm / 1024,
    "nodes_rss_mb_before": n0 / 1024, "nodes_rss_mb_after_mover": nm / 1024, "nodes_rss_mb_after_half": nh / 1024,
    "nodes_rss_mb_after": n1 / 1024,
    "nodes_heap_mb_before": h0 / 1024, "nodes_heap_mb_after_half": hh / 1024, "nodes_heap_mb_after": h1 / 1024,
    "invariants_after_edits": open(f"{work}/status_edited.txt").read().strip().split("\n")[-1],
}
with open(f"{out}/edits_summary.csv", "w") as f:
    f.write("metric,value\n")
    for k, v in summary.items(): f.write(f"{k},{v}\n")
with open(f"{out}/edits.md", "w") as f:
    s = summary
    f.write(f"# Live edits: {s['elements']:,} elements over {nodes} daemons\n\n")
    f.write(f"- Full placement (first frame's setup): {place_s:.2f} s; a frame with nothing to place: setup "
            f"{s['frame_setup_without_placement_s']:.3f} s, trace {s['trace_s']:.2f} s.\n")
    f.write(f"- Moving the {s['mover_elements']}-triangle mesh: {mover_s*1000:.0f} ms at the coordinator per edit "
            f"({s['mover_edit_wall_s_per_edit']*1000:.0f} ms at the CLI), {s['mover_passed_mean']:.0f} elements passed "
            f"between slots (max {s['mover_passed_max']}), {s['mover_rebuilt_mean']:.1f} slots rebuilt, {s['mover_built_mean']:.0f} elements built "
            f"into a BVH; next frame's setup "
            f"{s['next_frame_setup_s']:.3f} s. Edit to next frame = {100*s['edit_to_next_frame_over_placement']:.1f} % "
            f"of a full placement.\n")
    f.write(f"- {s['random_edits']} random sphere moves: {s['random_edits_per_s']:.1f} edits/s, "
            f"{s['random_passed_mean']:.2f} elements passed per edit (max {s['random_passed_max']}), "
            f"{s['random_rebuilt_mean']:.2f} slots rebuilt per edit, {s['random_built_mean']:.1f} elements built "
            f"(max {s['random_built_max']}); {s['placed_again']} edits needed a placement.\n")
    f.write(f"- Balance (max/mean per slot): {b_edit:.3f} after the edits, {b_fresh:.3f} for a fresh placement of "
            f"the edited file. Image after the edits vs the fresh placement's: max abs diff {diff}.\n")
    f.write(f"- `treeray status --check` after the edits: {s['invariants_after_edits']} ({check_wall:.1f} s).\n")
    f.write(f"- Resident memory: coordinator {s['coordinator_rss_mb_before']:.0f} -> {s['coordinator_rss_mb_after']:.0f} MB "
            f"(peak {s['coordinator_peak_mb']:.0f}), nodes together {s['nodes_rss_mb_before']:.0f} MB before the edits, "
            f"{s['nodes_rss_mb_after_mover']:.0f} after the 20 mover edits, {s['nodes_rss_mb_after_half']:.0f} after half "
            f"the random moves, {s['nodes_rss_mb_after']:.0f} after all; of it the nodes' heap in use "
            f"{s['nodes_heap_mb_before']:.0f} / {s['nodes_heap_mb_after_half']:.0f} / {s['nodes_heap_mb_after']:.0f} MB "
            f"(before / half / all).\n")
print(open(f"{out}/edits.md").read())
PY
