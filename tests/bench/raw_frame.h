// The yardstick for the node's frame throughput: a minimal Whitted tracer
// straight on Embree (float geometry, packets of kRawPacket rays, shading
// batched per packet, no per-ray allocation, no locks), rendering the same
// frame as `treeray render`: the camera's primaries, a shadow ray per light
// sample, reflected and refracted rays down to max_depth and min_weight.
// It has none of the spec's exactness (double re-check, ties, robust
// offsets); it is what "raw Embree" means in tests/bench/README.md.
#pragma once

#include <array>
#include <cstdint>

#include "absl/status/statusor.h"
#include "common/image.h"
#include "common/scene.h"

namespace treeray {

inline constexpr int kRawPacket = 8;  // AVX2's native width; 16 splits in two here

struct RawFrame {
  Image image;
  std::array<uint64_t, 4> rays{};  // by RayType: primary, shadow, reflected, refracted
  double build_seconds = 0;
  double trace_seconds = 0;
  uint64_t total_rays() const { return rays[0] + rays[1] + rays[2] + rays[3]; }
};

// Two of the Embree settings the node's intersector (common/intersector.cc)
// uses, to be given to the raw tracer one at a time: what each costs
// Embree itself, apart from what the node's own code does.
struct RawEmbreeSettings {
  bool compact = false;  // RTC_SCENE_FLAG_COMPACT, as the node builds
  bool filter = false;   // a filter function on the triangles that accepts every hit
};

// Renders `scene` (triangles, spheres and boxes; recentered at the camera
// as the nodes do) on `threads` threads.
absl::StatusOr<RawFrame> RenderRawFrame(Scene scene, int threads, RawEmbreeSettings settings = {});

}  // namespace treeray
