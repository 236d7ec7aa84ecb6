// `treeray tree`: how a scene spreads over N slots — per slot its code,
// elements, C/L/R intervals, fill and private-area share — with the
// invariant check and the balance figures, as text or as one JSON object.
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "common/scene_tree.h"
#include "proto/cluster.pb.h"

namespace treeray {

nlohmann::json TreeReportJson(const SceneTree& tree, const absl::Status& invariants,
                              uint64_t edit_transfers, int edits);
std::string TreeReportText(const nlohmann::json& report);

}  // namespace treeray

namespace treeray {

// Every invariant of the tree the nodes hold, from their Inspect answers
// (index = slot - 1): at each slot the rules on its C and its children's
// true subtree hulls, each stored child summary equal to that child's
// true hull and count, each store equal to its slot's state, and every
// id of the scene's `elements` held exactly once, and every ancestor's
// copy a slot holds of `copies_revision` (the one frames test; 0: none)
// equal to its source: same count and fingerprint. The first failure,
// naming the slot.
absl::Status CheckTreeInvariants(const std::vector<wire::NodeStatus>& slots, uint64_t elements,
                                 uint64_t copies_revision = 0);

}  // namespace treeray
