// Loads and validates a scene file (SCENE_FORMAT.md v1). Every error names
// where it is: the JSON path, or the mesh file and face/vertex.
#pragma once

#include <functional>
#include <istream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/scene.h"

namespace treeray {

// Where the mesh named by an object's "file" string is to be read from.
using MeshResolver = std::function<std::string(const std::string& file)>;

// Parses `json_text`; mesh paths are resolved against `base_dir`.
absl::StatusOr<Scene> ParseScene(const std::string& json_text,
                                 const std::string& base_dir);
// The same, with mesh files where `resolve` says (an uploaded scene's).
absl::StatusOr<Scene> ParseScene(const std::string& json_text, const MeshResolver& resolve);

// The "file" strings of the scene's mesh objects, in order and without
// repeats; what a remote render must upload. Validates nothing else.
absl::StatusOr<std::vector<std::string>> SceneMeshFiles(const std::string& json_text);
// The same read from a stream, holding none of the scene.
absl::StatusOr<std::vector<std::string>> SceneMeshFiles(std::istream& json);

// Reads the file at `path` and parses it with its folder as base_dir.
absl::StatusOr<Scene> LoadSceneFile(const std::string& path);

}  // namespace treeray
