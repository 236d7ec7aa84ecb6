// Conversion between the ray protocol's packets (node/slot_node.h) and
// their wire messages (proto/treeray.proto), with the validation a node
// applies to whatever a peer sends: nothing from the wire is trusted.
#pragma once

#include <cstdint>

#include "absl/status/statusor.h"
#include "common/camera.h"
#include "common/shading.h"
#include "node/slot_node.h"
#include "proto/treeray.pb.h"

namespace treeray {

// What a packet may refer to, for validation.
// What a receiver knows of the frame, to check packets and to rebuild
// what they leave off.
struct WireLimits {
  Slot slot_count = 1;
  uint32_t pixel_count = 0;
  uint32_t element_count = 0;
  int max_depth = 64;
  size_t max_batch = 1 << 16;  // packets in one batch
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

// A primary ray carries only its pixel, sample and search state: every
// node rebuilds the rest from the camera. A shadow ray carries its origin
// and light sample, not its direction and length. Fields the recursion mode never
// reads stay off the wire: `accumulate`
// carries no bounce factor, `return` no path weight on shadow rays (they
// spawn nothing). Read back, such a field is 0. kReturn on a radiance ray
// sends everything.
void ToWire(const RayPacket& p, wire::Ray& out, RecursionMode mode = RecursionMode::kReturn);
void ToWire(const ReturnPacket& p, wire::Return& out);

// Errors name the field and, through the caller, the peer.
absl::StatusOr<RayPacket> FromWire(const wire::Ray& in, const WireLimits& limits);
absl::StatusOr<ReturnPacket> FromWire(const wire::Return& in, const WireLimits& limits);
// Checks a batch's addressing and size, then every packet; `self` is the
// receiving slot.
absl::Status ValidateBatch(const wire::RayBatch& batch, Slot self, const WireLimits& limits);

}  // namespace treeray
