// Edits to a scene file, as `treeray edit` and `treeray animate` are to
// give them (README, "Edit files"): {"edits": [OP, ...]}, each OP one of
// insert (objects as in the scene format), remove and move (by object
// name), camera and lights, applied in order to the scene's JSON, all or
// none.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/scene_loader.h"

namespace treeray {

struct EditedScene {
  std::string json;         // the scene file after every operation
  int operations = 0;       // how many were applied
  int objects_changed = 0;  // inserted, removed or moved
  // Per object of the edited scene: its index in the scene before
  // (-1 = inserted), and whether its geometry is new (inserted or moved).
  // Objects of the scene before that no entry names were removed.
  std::vector<int> origin;
  std::vector<bool> reshaped;
  bool camera_changed = false;
  bool lights_changed = false;
};

// Applies the edit file `edits_json` to the scene file `scene_json`. Every
// operation is checked before any is kept: an unknown name, a malformed
// field or geometry the scene format refuses fails the whole file with the
// operation's path and field (`edits[2].objects[0].radius: ...`). What an
// operation brings (inserted objects, a moved object, a camera, lights) is
// loaded with the scene's materials, mesh files where `resolve` says.
// A move keeps each object's kind: a sphere takes a translation, rotation
// and uniform scale; a box a translation and positive scale per axis; a
// triangle or mesh any transform the format allows.
// The "file" strings of the mesh objects the edit file's inserts bring, in
// order and without repeats: what a remote edit uploads.
absl::StatusOr<std::vector<std::string>> EditMeshFiles(const std::string& edits_json);

absl::StatusOr<EditedScene> ApplyEdits(const std::string& scene_json, const std::string& edits_json,
                                       const MeshResolver& resolve);

}  // namespace treeray
