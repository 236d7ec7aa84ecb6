// Renders one frame of a scene in this process: sets up the scene-local
// frame, the node processor(s) and the camera, traces every pixel sample
// in either recursion mode, and assembles the image.
#pragma once

#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "common/image.h"
#include "common/scene.h"
#include "node/processor.h"

namespace treeray {

enum class RecursionMode { kAccumulate, kReturn };
const char* RecursionModeName(RecursionMode m);
absl::StatusOr<RecursionMode> ParseRecursionMode(const std::string& s);

struct RenderOptions {
  int threads = 0;  // 0 = all cores
  RecursionMode mode = RecursionMode::kAccumulate;
  // Called now and then from a worker with (pixels done, pixels in all).
  std::function<void(uint64_t, uint64_t)> progress;
};

struct FrameStats {
  double setup_seconds = 0;  // scene to local frame, BVH build
  double trace_seconds = 0;
  int threads = 0;
  uint64_t elements = 0;
  TraceCounters counters;
};

struct FrameResult {
  Image image;
  FrameStats stats;
};

// `scene` is taken by value: it is moved into the camera-local frame.
absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options);

}  // namespace treeray
