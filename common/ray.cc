#include "common/ray.h"

#include "absl/strings/str_format.h"

namespace treeray {

const char* RayTypeName(RayType t) {
  switch (t) {
    case RayType::kPrimary: return "primary";
    case RayType::kShadow: return "shadow";
    case RayType::kReflected: return "reflected";
    case RayType::kRefracted: return "refracted";
  }
  return "?";
}

std::string RayWork::ToString() const {
  return absl::StrFormat("Ray{%s depth=%d pixel=%d sample=%d o=%s d=%s t=[%g,%g] w=%s}",
                         RayTypeName(type), depth, pixel, sample, treeray::ToString(origin),
                         treeray::ToString(dir), tmin, tmax, treeray::ToString(weight));
}

}  // namespace treeray
