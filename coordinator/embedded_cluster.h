// The embedded default: the whole cluster in this process. N NodeServiceImpls
// serve their NodeService on in-process gRPC channels, a Coordinator places
// the scene through them and runs the frame: the same code, streams,
// batches and validation as the daemons over TCP.
#pragma once

#include <functional>
#include <memory>
#include <optional>

#include "absl/status/statusor.h"
#include "common/scene.h"
#include "coordinator/coordinator.h"

namespace treeray {

class InProcessNodes;

struct RenderOptions {
  int threads = 0;  // workers per node; 0 = all cores
  RecursionMode mode = RecursionMode::kAccumulate;
  int nodes = 1;          // slots of the tree
  uint64_t capacity = 0;  // elements per slot before balancing; 0 = ceil(E/N)
  bool copies = true;     // CoordinatorOptions::copies
  uint64_t whole_copy_bytes = kWholeSceneCopyBytes;  // CoordinatorOptions::whole_copy_bytes
  bool spread_primaries = true;                      // CoordinatorOptions::spread_primaries
  // Called now and then with (pixels issued, pixels in all).
  std::function<void(uint64_t, uint64_t)> progress;
  // What positions are made relative to (default: the camera's).
  std::optional<Vec3> origin;
  // Progressive frames (FrameRequest::passes), unless the request says.
  int passes = 1;
  std::function<void(const PassImage&)> on_pass;
  int tiles = 1;
  std::function<void(const PassImage&)> on_tile;
  // A one-pass frame's rows as they finish (FrameRequest::on_rows).
  std::function<absl::Status(const ImageRows&)> on_rows;
  // Before the frame, up to this many probe frames (1 spp, pixels not
  // kept) whose per-slot CPU balances the placement by work
  // (FrameRequest::balance_work); they stop when one places nothing.
  int balance_rounds = 0;
  double balance_min_gain = WorkBalance::kMinGain;  // CoordinatorOptions::balance_min_gain
};

// The nodes and the coordinator, kept for frames and edits one after
// another (`treeray edit`, `treeray animate` without --coordinator).
class EmbeddedCluster {
 public:
  static absl::StatusOr<std::unique_ptr<EmbeddedCluster>> Start(const RenderOptions& options);
  ~EmbeddedCluster();
  Coordinator& coordinator() { return *coordinator_; }
  // A frame of what is loaded, with the options' mode and progress.
  absl::StatusOr<FrameResult> Render(const FrameRequest& request = {});
  int threads() const { return threads_; }

 private:
  EmbeddedCluster() = default;
  RenderOptions options_;
  int threads_ = 0;
  std::unique_ptr<InProcessNodes> nodes_;
  std::unique_ptr<Coordinator> coordinator_;
};

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options);

}  // namespace treeray
