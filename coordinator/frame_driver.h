// A frame from start to the assembled image: the request resolved against
// the held scene and cut into passes over the samples and tiles of rows,
// each slice started on every node (the camera's last), polled until the
// cluster holds no packet, and collected as exact pixel sums; a slice that
// loses a node is re-run whole once the slot has a node again. Not
// thread-safe: the coordinator runs one frame, placement or edit at a time.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "cluster/film.h"
#include "cluster/frame_settings.h"
#include "coordinator/coordinator_options.h"
#include "coordinator/frame_request.h"
#include "coordinator/held_scene.h"
#include "coordinator/membership.h"
#include "coordinator/placement_driver.h"
#include "coordinator/tree_layout.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class FrameDriver {
 public:
  FrameDriver(const CoordinatorOptions& options, Membership& members, HeldScene& scene,
              PlacementDriver& placement)
      : options_(options), members_(members), scene_(scene), placement_(placement) {}

  // One pass, or `passes` of them in `tiles` each; or one pass in strips
  // whose rows go to request.on_rows as each ends.
  absl::StatusOr<FrameResult> Render(const FrameRequest& request, TreeLayout& layout);

 private:
  // The request with the held scene's size and spp where it left them,
  // checked; and the scene version every slice must find.
  absl::StatusOr<FrameRequest> Resolve(const FrameRequest& request, uint64_t* version) const;
  // Places the held scene where a node lacks it.
  absl::Status PlaceIfNeeded(const HeldScene::Snapshot& held, const std::vector<Member>& members,
                             TreeLayout& layout);
  // Pixels per strip: kStripPixels, or fewer where a node's --memory
  // leaves less room for a strip's sums than that (each node is asked).
  uint64_t StripPixels() const;
  // A one-pass frame strip by strip, each strip's pixels to on_rows.
  absl::StatusOr<FrameResult> RenderInStrips(const FrameRequest& request, TreeLayout& layout);
  // One slice of a frame, re-run whole on the repaired tree when a node is lost.
  // `recoveries`: the frame's lost nodes so far (its slices share the
  // frame's --max-recoveries).
  absl::StatusOr<FrameResult> RenderSlice(const FrameRequest& request, const FrameSlice& slice,
                                          int* recoveries, TreeLayout& layout);
  // Gives every lost slot a node and refills the tree; the events say how.
  absl::StatusOr<std::vector<std::string>> Recover(
      const std::vector<std::pair<Slot, std::string>>& lost, const std::string& at,
      absl::Duration wait, const absl::Status& why, TreeLayout& layout);
  // One try at a slice on the members as they are.
  absl::StatusOr<FrameResult> TrySlice(const FrameRequest& request, const FrameSlice& slice,
                                       TreeLayout& layout);
  // Every other node at once, then the camera's.
  absl::Status StartEverywhere(const std::vector<wire::NodeService::Stub*>& stubs,
                               const wire::FrameSetup& setup, Slot camera_slot);
  // Polls every node at once until the frame is over (the double count),
  // reporting progress (pixels from `first_pixel` on, as the slots issued
  // them); fails on a dead node, a node's error or a cancel. The first
  // poll lets the slots issue when the frame spreads its primaries.
  absl::Status AwaitFrameEnd(const std::vector<wire::NodeService::Stub*>& stubs, uint64_t frame,
                             uint64_t first_pixel, uint64_t pixels_total,
                             const FrameRequest& request, uint64_t* peak_in_flight);
  // A node's error reported in a poll; if a node is gone, says that instead.
  absl::Status ReportedError(const std::vector<wire::NodeService::Stub*>& stubs,
                             const absl::Status& reported) const;
  // Each node's pixel sums into `film`, its counters and traffic into `stats`.
  absl::Status CollectFrames(const std::vector<wire::NodeService::Stub*>& stubs, uint64_t frame,
                             uint64_t pixels_total, Film& film, FrameStats& stats,
                             double* first_pixel);

  const CoordinatorOptions& options_;
  Membership& members_;
  HeldScene& scene_;
  PlacementDriver& placement_;
  uint64_t frame_id_ = 0;
};

}  // namespace treeray
