// Loads and validates a scene file (SCENE_FORMAT.md v1). Every error names
// where it is: the JSON path, or the mesh file and face/vertex.
#pragma once

#include <array>
#include <functional>
#include <istream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/scene.h"

namespace treeray {

// Where the mesh named by an object's "file" string is to be read from,
// or why that name is refused (an upload's scene may name only what the
// upload carried); the loader puts the JSON path before the message.
using MeshResolver = std::function<absl::StatusOr<std::string>(const std::string& file)>;

// Where a parse puts the elements it reads, in id (file) order.
class ElementSink {
 public:
  virtual ~ElementSink() = default;
  // The next element; its id is the number given before it.
  virtual absl::Status Add(const Element& e) = 0;
  // A mesh object's triangles come after BeginMesh, each with the mesh's
  // vertex and normal indices of its corners, so that a store can share
  // them as the file does.
  virtual void BeginMesh(size_t /*vertices*/, size_t /*normals*/) {}
  virtual absl::Status AddMeshTriangle(const Element& e,
                                       const std::array<uint32_t, 3>& /*vertices*/,
                                       const std::array<int32_t, 3>& /*normals*/) {
    return Add(e);
  }
};

// A scene whose elements went to a sink as they were read.
struct StreamedScene {
  Scene scene;  // all but the elements and the objects' list
  uint64_t elements = 0;
  uint64_t degenerate_dropped = 0;
};

// Parses `json` with the same rules and errors as ParseScene, each
// element given to `sink` as it is read and none kept: what a scene's
// parse holds is its materials, lights and the objects' names (for the
// rule that names are unique), not its elements. Elements before an
// error have gone to the sink.
absl::StatusOr<StreamedScene> StreamScene(std::istream& json, const MeshResolver& resolve,
                                          ElementSink& sink);

// Parses `json_text`; mesh paths are resolved against `base_dir`.
absl::StatusOr<Scene> ParseScene(const std::string& json_text, const std::string& base_dir);
// The same, with mesh files where `resolve` says (an uploaded scene's).
absl::StatusOr<Scene> ParseScene(const std::string& json_text, const MeshResolver& resolve);

// A mesh or model object's "file" string and where it stands ("objects[3].file").
struct MeshReference {
  std::string file;
  std::string json_path;
  bool model = false;  // a gltf or obj object, whose side files (buffers, MTL) go with it
};
// Every mesh and model object's reference, in file order (a file named
// twice is listed twice). Validates nothing else.
absl::StatusOr<std::vector<MeshReference>> SceneMeshReferences(std::istream& json);

// The "file" strings of the scene's mesh objects, in order and without
// repeats; what a remote render must upload. Validates nothing else.
absl::StatusOr<std::vector<std::string>> SceneMeshFiles(const std::string& json_text);
// The same read from a stream, holding none of the scene.
absl::StatusOr<std::vector<std::string>> SceneMeshFiles(std::istream& json);

// Reads the file at `path` and parses it with its folder as base_dir.
absl::StatusOr<Scene> LoadSceneFile(const std::string& path);

}  // namespace treeray
