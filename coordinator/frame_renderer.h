// Renders one frame of a scene in this process: spreads the elements over
// N slots of the tree of processors, gives each slot its SlotNode, and runs
// the frame with every ray travelling between slots as a packet, in either
// recursion mode. N = 1 is one slot holding everything.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/image.h"
#include "common/scene.h"
#include "node/peer_links.h"
#include "node/slot_node.h"

namespace treeray {

struct RenderOptions {
  int threads = 0;  // 0 = all cores
  RecursionMode mode = RecursionMode::kAccumulate;
  int nodes = 1;          // slots of the tree
  uint64_t capacity = 0;  // elements per slot before balancing; 0 = ceil(E/N)
  // Called now and then from a worker with (pixels done, pixels in all).
  std::function<void(uint64_t, uint64_t)> progress;
};


struct FrameStats {
  double setup_seconds = 0;  // local frame, placement, BVH builds
  double trace_seconds = 0;
  double first_pixel_seconds = 0;  // from the start of the frame's setup
  int threads = 0;
  int nodes = 1;
  Slot camera_slot = 1;
  uint64_t elements = 0;
  TraceCounters counters;         // all slots
  SlotCounters totals;            // all slots
  std::vector<SlotCounters> per_slot;  // index = slot - 1
  std::vector<LinkTraffic> links;      // wire traffic, index = from * (nodes + 1) + to
};

struct FrameResult {
  Image image;
  FrameStats stats;
};

// `scene` is taken by value: it is moved into the camera-local frame.
absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options);

}  // namespace treeray
