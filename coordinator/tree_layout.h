// What the coordinator knows of the placed tree: each slot's C box
// (routing), subtree box and element count as placement and every edit
// since reported them, and the placement's settings (capacity, the reach
// the nodes' float margins allow, the edit key).
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "common/geometry.h"
#include "common/tree_slots.h"
#include "proto/cluster.pb.h"

namespace treeray {

struct TreeLayout {
  // Index = slot (0 unused).
  std::vector<Box> c_boxes;
  std::vector<Box> subtree_boxes;
  std::vector<uint64_t> counts;
  uint64_t capacity = 0;
  double configured_reach = 0;
  uint64_t edit_key = 0;  // the placement's (NodeConfig.edit_key)
  // Changes (to a fresh random value) with every placement and every
  // slot's summary an edit sends: copies (node/slot_copies.h)
  // are of one revision, and `copies_revision` is the one the nodes hold
  // (0: none).
  uint64_t revision = 0;
  uint64_t copies_revision = 0;
  // Each slot's share of the runs of primaries (index = slot - 1), set by
  // work-aware balancing for this placement; empty = even.
  std::vector<double> issue_shares;

  // Empty boxes and counts for `n` slots.
  void Reset(Slot n);
  // A slot's summary (slot within range, boxes valid, else an error and
  // nothing changed).
  absl::Status Update(const wire::SlotSummary& s, Slot n);
  // The camera's node: the deepest slot of `n` whose subtree box holds the
  // eye (camera-relative), among subtrees that hold anything.
  Slot CameraSlot(const Vec3& eye, Slot n) const;
};

}  // namespace treeray
