// An edit file applied to the held scene (README, "Edit files") and to the
// tree the nodes hold, by the interval rules: the root takes one batch and
// only the slots whose elements change rebuild (node/slot_edits.h). An
// edit that cannot go to the tree (too large, reaching past the nodes'
// float margins, or a node that failed it) is kept and placed again, whole,
// at the next frame. Not thread-safe: the coordinator runs one frame,
// placement or edit at a time.
#pragma once

#include <map>
#include <string>

#include "absl/status/statusor.h"
#include "coordinator/coordinator_options.h"
#include "coordinator/held_scene.h"
#include "coordinator/membership.h"
#include "coordinator/tree_layout.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class EditDriver {
 public:
  EditDriver(const CoordinatorOptions& options, Membership& members, HeldScene& scene)
      : options_(options), members_(members), scene_(scene) {}

  // `files`: mesh files the edit's inserted objects name ("file" string ->
  // a path here; moved into the scene's folder).
  absl::StatusOr<wire::EditSummary> Apply(const std::string& edits_json,
                                          std::map<std::string, std::string> files,
                                          TreeLayout& layout);

 private:
  // The edit's mesh files join the scene's folder (they are the scene's now).
  absl::Status AdoptFiles(const SceneSource& source, std::map<std::string, std::string>& files);
  // The edited scene is the held one from here; `replace`: its tree is
  // placed again, whole, at the next frame, for the reason `why`.
  void Commit(const SceneEdit& change, bool replace, const std::string& why, double seconds,
              wire::EditSummary& summary);
  // The change as one batch for the root; `edit_key`: the placement's.
  static wire::EditBatch BatchFor(const SceneEdit& change, uint64_t edit_key);
  // Sends the batch down the tree from the root and takes the slots'
  // summaries; an error says why the edit goes as a placement instead
  // (`replace_why`), or is the node's.
  absl::Status SendToTree(wire::NodeService::Stub& root, const wire::EditBatch& batch,
                          TreeLayout& layout, wire::EditSummary& summary, std::string* replace_why);

  const CoordinatorOptions& options_;
  Membership& members_;
  HeldScene& scene_;
};

}  // namespace treeray
