// What the edit and animate subcommands share: a scene loaded (editable)
// into a tree in this process, and the files an edit names.
#pragma once

#include <map>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "cluster/packets.h"
#include "coordinator/embedded_cluster.h"

namespace treeray {

absl::StatusOr<std::string> ReadText(const std::string& path);
// The folder a file is in ("." for a bare name).
std::string Folder(const std::string& path);
// Mesh files an edit's inserts name, read from the edit file's folder.
std::map<std::string, std::string> EditFiles(const std::string& edits_json,
                                             const std::string& base_dir);
// The embedded cluster of --nodes with the scene at `scene_path` loaded
// (editable) and placed.
absl::StatusOr<std::unique_ptr<EmbeddedCluster>> EmbeddedWithScene(const std::string& scene_path,
                                                                   RecursionMode mode);

}  // namespace treeray
