// `treeray tree`: how a scene spreads over N slots — per slot its code,
// elements, C/L/R intervals, fill and private-area share — with the
// invariant check and the balance figures, as text or as one JSON object.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "common/scene_tree.h"

namespace treeray {

nlohmann::json TreeReportJson(const SceneTree& tree, const absl::Status& invariants, uint64_t edit_transfers,
                              int edits);
std::string TreeReportText(const nlohmann::json& report);

}  // namespace treeray
