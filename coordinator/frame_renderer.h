// The embedded default: the whole cluster in this process. N NodeHosts
// serve their NodeService on in-process gRPC channels, a Coordinator places
// the scene through them and runs the frame: the same code, streams,
// batches and validation as the daemons over TCP.
#pragma once

#include <functional>

#include "absl/status/statusor.h"
#include "common/scene.h"
#include "coordinator/coordinator.h"

namespace treeray {

struct RenderOptions {
  int threads = 0;  // workers per node; 0 = all cores
  RecursionMode mode = RecursionMode::kAccumulate;
  int nodes = 1;          // slots of the tree
  uint64_t capacity = 0;  // elements per slot before balancing; 0 = ceil(E/N)
  // Called now and then with (pixels issued, pixels in all).
  std::function<void(uint64_t, uint64_t)> progress;
};

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options);

}  // namespace treeray
