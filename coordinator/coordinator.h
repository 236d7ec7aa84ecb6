// The cluster's coordinator: who hosts which slot (Membership), the held
// scene (kept, so that a node that restarts is refilled), placement
// through the nodes' own balancing (PlacementDriver), frames from start to
// the assembled image (FrameDriver) and edits (EditDriver), one at a time.
// The treeray-coordinator daemon serves it (coordinator_service.h); the
// embedded renderer calls it directly over in-process channels.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/scene.h"
#include "coordinator/activity.h"
#include "coordinator/coordinator_options.h"
#include "coordinator/edit_driver.h"
#include "coordinator/frame_driver.h"
#include "coordinator/frame_request.h"
#include "coordinator/held_scene.h"
#include "coordinator/membership.h"
#include "coordinator/node_calls.h"
#include "coordinator/placement_driver.h"
#include "coordinator/scene_source.h"
#include "coordinator/tree_layout.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class Coordinator {
 public:
  explicit Coordinator(CoordinatorOptions options);
  // This coordinator's random key, told to each node that registers: the
  // calls that change a slot's share carry it (cluster/transport.h).
  uint64_t cluster_key() const { return cluster_key_; }

  Slot slot_count() const { return options_.nodes; }
  // A node at `address` joins as slot `wanted` (0 = the lowest free one,
  // or its own again). With every slot taken, a node that names none
  // becomes a spare (returns 0): a frame that loses a node takes it. A
  // slot that registers again (a restarted node) gets the scene again
  // before the next frame; registering again is the node's heartbeat.
  // `memory_bytes`: what the node may hold (0 = not said).
  absl::StatusOr<Slot> Register(const std::string& address, Slot wanted,
                                uint64_t memory_bytes = 0) {
    return members_.Register(address, wanted, memory_bytes);
  }
  // Takes a validated scene; it is placed over the nodes at the next frame.
  // `origin`: what positions are made relative to (default: the camera).
  void LoadScene(Scene scene, std::optional<Vec3> origin = std::nullopt);
  // An uploaded scene, with a fingerprint of the bytes it came from.
  void LoadScene(std::shared_ptr<const SceneSource> scene, uint64_t fingerprint,
                 wire::SceneInfo info) {
    scene_.Load(std::move(scene), fingerprint, std::move(info));
  }
  // What is held, when it came from exactly these bytes.
  std::optional<wire::SceneInfo> SceneWithFingerprint(uint64_t fingerprint) const {
    return scene_.WithFingerprint(fingerprint);
  }
  absl::StatusOr<FrameResult> RenderFrame(const FrameRequest& request);
  // Places the loaded scene over the nodes now when they do not hold it
  // (a frame does it anyway): edits after it go to the tree.
  absl::Status Place();
  // Applies an edit file to the loaded scene (README, "Edit files") and
  // to the tree the nodes hold, by the interval rules: only the slots
  // whose elements change rebuild. Waits for a frame in flight. A bad
  // edit fails whole, naming the operation and field, and changes
  // nothing. `files`: mesh files the edit's inserted objects name ("file"
  // string -> a path here; moved into the scene's folder).
  absl::StatusOr<wire::EditSummary> Edit(const std::string& edits_json,
                                         std::map<std::string, std::string> files);
  // Each slot's interval state and store check (NodeService.Inspect).
  absl::StatusOr<std::vector<wire::NodeStatus>> InspectSlots();
  uint64_t element_count() const;  // the loaded scene's, as edited
  // The revision of the copies frames test now (0: none).
  uint64_t CopiesRevision();
  wire::ClusterStatus Status();
  Activity activity() const { return activity_.Get(); }

 private:
  const CoordinatorOptions options_;
  const uint64_t cluster_key_;
  ActivityLog activity_;
  Membership members_;
  HeldScene scene_;
  PlacementDriver placement_;
  FrameDriver frames_;
  EditDriver edits_;
  // One frame, placement or edit at a time: the drivers are not
  // thread-safe, and the layout is theirs.
  absl::Mutex frame_mu_;
  TreeLayout layout_ ABSL_GUARDED_BY(frame_mu_);
};

}  // namespace treeray
