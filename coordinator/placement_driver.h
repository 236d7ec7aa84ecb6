// Placement of the held scene over the nodes: boundaries for every slot
// chosen from a sample of the elements' boxes (common/placement_plan.h),
// each slot configured (its peers, materials, lights, capacity, split),
// then every element streamed into the root, which keeps its share and
// passes the rest on as it reads them, as every slot below does
// (node/placement.h); the slots' summaries become the tree layout. Not thread-safe: the coordinator
// runs one frame, placement or edit at a time.
#pragma once

#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "cluster/frame_stats.h"
#include "common/placement_plan.h"
#include "coordinator/activity.h"
#include "coordinator/coordinator_options.h"
#include "coordinator/held_scene.h"
#include "coordinator/membership.h"
#include "coordinator/tree_layout.h"
#include "coordinator/work_balance.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class PlacementDriver {
 public:
  PlacementDriver(const CoordinatorOptions& options, uint64_t cluster_key, Membership& members,
                  HeldScene& scene, ActivityLog& activity)
      : options_(options),
        cluster_key_(cluster_key),
        members_(members),
        scene_(scene),
        activity_(activity) {}

  // Whether placement (and a frame) can run: every slot has a node and a
  // scene is held.
  absl::Status CheckReady() const;
  // Places the held scene when a node lacks it: `need_place`, or a node
  // that restarted empty under the same address (each is asked).
  absl::Status EnsurePlaced(const std::vector<wire::NodeService::Stub*>& stubs, bool need_place,
                            TreeLayout& layout);
  // Places it now, whatever the nodes hold.
  absl::Status Place(TreeLayout& layout);
  // Work-aware balancing (coordinator/work_balance.h): fits the weights to
  // a frame's per-slot CPU and, when boundaries weighed by them would
  // spread the work enough better and fit every node's --memory, places
  // the scene again with them (and sends its copies); else deals the next
  // frames' primaries by that CPU (layout.issue_shares). True when either
  // changed.
  absl::StatusOr<bool> BalanceWork(const FrameStats& stats,
                                   const std::vector<wire::NodeService::Stub*>& stubs,
                                   TreeLayout& layout);
  // Sends copies down the tree (coordinator/copies_sender.h): the whole
  // scene's when small, else ancestors' sets; when the layout changed
  // since they were sent. The copies are a cache: a
  // failure is logged and leaves the frames without them (revision 0).
  void EnsureCopies(const std::vector<wire::NodeService::Stub*>& stubs, TreeLayout& layout);
  // Before a frame of a textured scene: each slot gets the textures its
  // elements use and it lacks (coordinator/texture_sender.h).
  // Returns the bytes each slot holds then (empty: the scene has none).
  absl::StatusOr<std::vector<uint64_t>> EnsureTextures(
      const std::vector<wire::NodeService::Stub*>& stubs, const TextureSet& textures,
      uint64_t scene_version);

 private:
  // Fails before anything moves when the nodes together cannot keep the
  // scene (each said its --memory).
  absl::Status CheckFits(uint64_t elements, const std::vector<Member>& members) const;
  // Fails before anything moves when a slot's expected share does not fit
  // its node's --memory, naming the slot and the bytes.
  absl::Status CheckShares(const PlacementPlan& plan, const std::vector<Member>& members) const;
  // `given`: the plan to place by (null: the paper's, by counts).
  absl::Status PlaceWith(const PlacementPlan* given, TreeLayout& layout);
  // The capacity a placement by counts gives each slot.
  uint64_t BaseCapacity(uint64_t elements) const;
  // `plan`: null for a tree of one slot.
  absl::Status ConfigureSlots(const SceneSource& source, uint64_t version,
                              const std::vector<Member>& members, const PlacementPlan* plan,
                              TreeLayout& layout);
  // Every element into the root as it is read (for an upload, parsed
  // again from its files): the coordinator holds a batch, not the scene.
  absl::Status StreamToRoot(const SceneSource& source, wire::NodeService::Stub& root,
                            wire::PlaceReply& reply);
  absl::Status TakeSummaries(const wire::PlaceReply& reply, TreeLayout& layout) const;

  const CoordinatorOptions& options_;
  const uint64_t cluster_key_;
  Membership& members_;
  HeldScene& scene_;
  ActivityLog& activity_;
  WorkBalance balance_;
};

}  // namespace treeray
