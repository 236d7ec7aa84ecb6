// `treeray tree`: how a scene spreads over a tree of N slots by the
// interval rules, without rendering (common/scene_tree.h).
#include <cstdio>

#include "absl/flags/flag.h"
#include "cli/cli_flags.h"
#include "cli/commands.h"
#include "cli/tree_report.h"
#include "common/scene_loader.h"
#include "common/scene_tree.h"

namespace treeray {

int RunTree(const std::vector<char*>& args) {
  if (args.size() != 3) {
    std::fprintf(
        stderr,
        "usage: treeray tree SCENE.json --nodes N [--capacity K] [--edits M --seed S] [--json]\n");
    return kExitBadInput;
  }
  if (absl::GetFlag(FLAGS_nodes) < 0)
    return Fail(absl::InvalidArgumentError("--nodes: must be >= 1"));
  const int nodes = absl::GetFlag(FLAGS_nodes) > 0 ? absl::GetFlag(FLAGS_nodes) : 7;
  auto capacity = ParseCapacity(absl::GetFlag(FLAGS_capacity));
  if (!capacity.ok()) return Fail(capacity.status());
  const int edits = absl::GetFlag(FLAGS_edits);
  if (nodes < 1 || nodes > 1 << 20)
    return Fail(absl::InvalidArgumentError("--nodes: must be 1..1048576"));
  if (edits < 0) return Fail(absl::InvalidArgumentError("--edits: must be >= 0"));
  auto scene = LoadSceneFile(args[2]);
  if (!scene.ok()) return Fail(scene.status());
  SceneTree tree(*scene, static_cast<Slot>(nodes), *capacity);
  uint64_t transfers = 0;
  if (edits > 0) {
    auto moved = tree.RandomEdits(edits, absl::GetFlag(FLAGS_seed));
    if (!moved.ok()) return Fail(moved.status());
    transfers = *moved;
  }
  const absl::Status invariants = tree.tree().CheckInvariants();
  const nlohmann::json report = TreeReportJson(tree, invariants, transfers, edits);
  if (absl::GetFlag(FLAGS_json)) {
    std::printf("%s\n", report.dump(2).c_str());
  } else {
    std::printf("%s", TreeReportText(report).c_str());
  }
  return invariants.ok() ? 0 : 1;
}

}  // namespace treeray
