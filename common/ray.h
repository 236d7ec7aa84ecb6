// A ray as a self-contained work item: everything a node needs to trace it
// and to credit what it finds, with no reference to where it came from.
#pragma once

#include <cstdint>
#include <string>

#include "common/geometry.h"
#include "common/scene.h"
#include "common/surface_hit.h"

namespace treeray {

enum class RayType : uint8_t { kPrimary = 0, kShadow = 1, kReflected = 2, kRefracted = 3 };
inline constexpr int kRayTypeCount = 4;
const char* RayTypeName(RayType t);

struct RayWork {
  RayType type = RayType::kPrimary;
  uint8_t depth = 0;
  uint32_t pixel = 0;           // row * width + column
  uint32_t sample = 0;          // sample index within the pixel
  uint64_t path = 1;            // bounce path code (1, then 3p+1 reflect / 3p+2 refract)
  ElementId skip = kNoElement;  // element whose surface the ray leaves
  bool inward = false;          // ... going into it (common/surface_hit.h)
  // Shadow rays: the light and its sample they aim at; direction and tmax
  // follow from these and the origin (AimShadowRay, common/shading.h).
  uint32_t light = 0;
  uint16_t light_sample = 0;  // below the light's samples (at most 4096)
  Vec3 origin{0};
  Vec3 dir{0};  // unit
  double tmin = 0;
  double tmax = kInfinity;
  // Radiance rays: the path weight (product of reflect'/transmit' factors
  // from the camera). Shadow rays: the weighted contribution if unoccluded.
  Vec3 weight{1};
  // This bounce's own factor: reflect'/transmit' for radiance rays, the
  // unweighted light term for shadow rays (used by `return` mode).
  Vec3 factor{1};

  std::string ToString() const;
};

class Camera;
// Sample `sample` of pixel `pixel` (row * width + column) as a primary ray:
// a function of the camera, the image width, the seed and spp alone, so
// any node rebuilds it exactly from (pixel, sample).
RayWork MakePrimaryRay(const Camera& camera, int width, uint32_t seed, int spp, uint32_t pixel,
                       uint32_t sample);

// The segment the element tests search (common/surface_hit.h).
inline RaySegment SegmentOf(const RayWork& r) {
  return {r.origin, r.dir, r.tmin, r.tmax, r.skip, r.inward};
}

}  // namespace treeray
