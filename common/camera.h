// The pinhole camera rule of SCENE_FORMAT.md: raster point -> ray direction.
#pragma once

#include "common/geometry.h"
#include "common/scene.h"

namespace treeray {

class Camera {
 public:
  Camera(const CameraSpec& spec, ImageSize image);

  const Vec3& position() const { return position_; }
  // Unit direction through continuous raster point (x, y); x in [0, width]
  // from the left, y in [0, height] from the top.
  Vec3 Direction(double x, double y) const;

 private:
  Vec3 position_, f_, r_, u_;
  double h_ = 1, aspect_ = 1;
  double width_ = 1, height_ = 1;
};

}  // namespace treeray
