#include "common/camera.h"

#include <gtest/gtest.h>

#include <cmath>

namespace treeray {
namespace {

TEST(Camera, PixelCentreMapsToSpecDirection) {
  CameraSpec spec;
  spec.position = Vec3(1, 2, 3);
  spec.look_at = Vec3(1, 2, -7);
  spec.up = Vec3(0, 1, 0);
  spec.vfov_deg = 60;
  const ImageSize image{200, 100};
  const Camera cam(spec, image);
  const Vec3 f(0, 0, -1), r(1, 0, 0), u(0, 1, 0);
  const double h = std::tan(glm::radians(30.0)), a = 2.0;
  for (auto [i, j] : {std::pair{0, 0}, {199, 99}, {57, 13}, {100, 50}}) {
    const double x = i + 0.5, y = j + 0.5;
    const Vec3 want = glm::normalize(f + (2 * x / 200 - 1) * h * a * r + (1 - 2 * y / 100) * h * u);
    const Vec3 got = cam.Direction(x, y);
    EXPECT_NEAR(glm::length(got - want), 0, 1e-14) << i << "," << j;
  }
}

TEST(Camera, CornersAndCentre) {
  CameraSpec spec;
  spec.position = Vec3(0);
  spec.look_at = Vec3(0, 0, -1);
  spec.vfov_deg = 90;
  const Camera cam(spec, {100, 100});
  const Vec3 c = cam.Direction(50, 50);
  EXPECT_NEAR(c.z, -1, 1e-15);
  // vfov 90: the top edge centre is 45 degrees up.
  const Vec3 top = cam.Direction(50, 0);
  EXPECT_NEAR(top.y, std::sqrt(0.5), 1e-15);
  // Row 0 is at the top, column 0 at the left.
  EXPECT_LT(cam.Direction(0, 50).x, 0);
  EXPECT_GT(cam.Direction(50, 0).y, 0);
}

TEST(Camera, TiltedUpIsOrthogonalised) {
  CameraSpec spec;
  spec.position = Vec3(0);
  spec.look_at = Vec3(0, 0, -1);
  spec.up = Vec3(0, 1, 1);  // not perpendicular to f
  spec.vfov_deg = 40;
  const Camera cam(spec, {10, 10});
  const Vec3 top = cam.Direction(5, 0);
  EXPECT_NEAR(top.x, 0, 1e-15);
  EXPECT_GT(top.y, 0);
}

}  // namespace
}  // namespace treeray
