#include "common/camera.h"

#include <cmath>

namespace treeray {

Camera::Camera(const CameraSpec& spec, ImageSize image)
    : position_(spec.position), width_(image.width), height_(image.height) {
  f_ = glm::normalize(spec.look_at - spec.position);
  r_ = glm::normalize(glm::cross(f_, spec.up));
  u_ = glm::cross(r_, f_);
  h_ = std::tan(glm::radians(spec.vfov_deg) / 2);
  aspect_ = width_ / height_;
}

Vec3 Camera::Direction(double x, double y) const {
  return glm::normalize(f_ + (2 * x / width_ - 1) * h_ * aspect_ * r_ +
                        (1 - 2 * y / height_) * h_ * u_);
}

}  // namespace treeray
