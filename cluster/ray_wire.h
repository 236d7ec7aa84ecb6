// The ray protocol's wire codec: ray and return packets (cluster/packets.h)
// as packed records in one bytes field per batch (proto/treeray.proto
// RayBatch), and the validation a node applies to whatever a peer sends:
// nothing from the wire is trusted. The record layout is described once,
// in wire.cc.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "cluster/packets.h"
#include "common/camera.h"
#include "common/shading.h"
#include "proto/treeray.pb.h"

namespace treeray {

// What a receiver knows of the frame, to check packets and to rebuild
// what they leave off.
struct WireLimits {
  Slot slot_count = 1;
  uint32_t pixel_count = 0;
  uint32_t element_count = 0;
  int max_depth = 64;
  size_t max_batch = 1 << 16;  // packets in one batch
  // The frame's mode: it decides which of a ray's weights travel.
  RecursionMode mode = RecursionMode::kReturn;
  // Primary rays travel as (pixel, sample) and are rebuilt from these
  // (common/ray.h MakePrimaryRay); without a camera they are refused.
  const Camera* camera = nullptr;
  int width = 0;
  uint32_t seed = 0;
  int spp = 1;
  // Shadow rays travel as their origin and light sample and are aimed
  // again from these (common/shading.h AimShadowRay); without lights they
  // are refused.
  const std::vector<Light>* lights = nullptr;
};

// Builds one batch from `from` to `to`: records are appended as packets
// come and the batch is taken whole. A primary ray is its pixel, sample and
// search state; a shadow ray its origin and light sample; weights a float
// each when they are floats (the shading rounds them so), else doubles;
// fields the mode never reads are left off.
class BatchWriter {
 public:
  BatchWriter(Slot from, Slot to, RecursionMode mode);
  // Each returns the bytes the record added.
  size_t Add(const RayPacket& p);
  size_t Add(const ReturnPacket& p);
  uint32_t packets() const { return rays_ + returns_; }
  size_t bytes() const { return records_.size() + return_records_.size(); }
  // The batch so far; the writer starts empty again.
  wire::RayBatch Take();

 private:
  const Slot from_, to_;
  const RecursionMode mode_;
  uint32_t rays_ = 0, returns_ = 0;
  std::string records_;         // ray records
  std::string return_records_;  // kept apart: they follow the rays
};

struct DecodedBatch {
  Slot from = 0;
  std::vector<RayPacket> rays;
  std::vector<ReturnPacket> returns;
};

// Checks a batch's addressing and size and decodes every record; the
// first bad record fails the whole batch, naming the sender and the record
// (`rays[i]`, `returns[i]`). `self` is the receiving slot.
absl::StatusOr<DecodedBatch> DecodeBatch(const wire::RayBatch& batch, Slot self,
                                         const WireLimits& limits);

}  // namespace treeray
