#include "common/ray.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "common/camera.h"
#include "common/sampling.h"

namespace treeray {

const char* RayTypeName(RayType t) {
  switch (t) {
    case RayType::kPrimary:
      return "primary";
    case RayType::kShadow:
      return "shadow";
    case RayType::kReflected:
      return "reflected";
    case RayType::kRefracted:
      return "refracted";
  }
  return "?";
}

RayWork MakePrimaryRay(const Camera& camera, int width, uint32_t seed, int spp, uint32_t pixel,
                       uint32_t sample) {
  const glm::dvec2 off = PixelSampleOffset(seed, pixel, sample, static_cast<uint32_t>(spp));
  RayWork r;
  r.type = RayType::kPrimary;
  r.pixel = pixel;
  r.sample = sample;
  r.origin = camera.position();
  r.dir = camera.Direction(static_cast<double>(pixel % static_cast<uint32_t>(width)) + off.x,
                           static_cast<double>(pixel / static_cast<uint32_t>(width)) + off.y);
  return r;
}

std::string RayWork::ToString() const {
  return absl::StrFormat("Ray{%s depth=%d pixel=%d sample=%d o=%s d=%s t=[%g,%g] w=%s}",
                         RayTypeName(type), depth, pixel, sample, treeray::ToString(origin),
                         treeray::ToString(dir), tmin, tmax, treeray::ToString(weight));
}

}  // namespace treeray
