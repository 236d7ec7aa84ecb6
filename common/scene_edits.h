// Edits to a scene file, as `treeray edit` and `treeray animate` are to
// give them (README, "Edit files"): {"edits": [OP, ...]}, each OP one of
// insert (objects as in the scene format), remove and move (by object
// name), camera and lights, applied in order to the scene's JSON, all or
// none.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "common/scene_loader.h"

namespace treeray {

struct EditedScene {
  std::string json;       // the scene file after every operation
  int operations = 0;     // how many were applied
  int objects_changed = 0;  // inserted, removed or moved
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
absl::StatusOr<EditedScene> ApplyEdits(const std::string& scene_json, const std::string& edits_json,
                                       const MeshResolver& resolve);

}  // namespace treeray
