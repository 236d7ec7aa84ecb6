// Loads and validates a scene file (SCENE_FORMAT.md v1). Every error names
// where it is: the JSON path, or the mesh file and face/vertex.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "common/scene.h"

namespace treeray {

// Parses `json_text`; mesh paths are resolved against `base_dir`.
absl::StatusOr<Scene> ParseScene(const std::string& json_text,
                                 const std::string& base_dir);

// Reads the file at `path` and parses it with its folder as base_dir.
absl::StatusOr<Scene> LoadSceneFile(const std::string& path);

}  // namespace treeray
