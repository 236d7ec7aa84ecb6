// An independent reference for the stiff-scene tests: SCENE_FORMAT.md's
// camera and Whitted model traced brute force over every element in long
// double (x87 extended: 64-bit mantissa), in the scene's own world
// coordinates, with its own intersection code. It shares nothing with the
// renderer but the scene model, so agreement means the renderer's double
// decisions, offsets and re-centring are right, not merely consistent.
// spp 1 (pixel centres), point and directional lights, flat triangles.
#pragma once

#include "absl/status/statusor.h"
#include "common/image.h"
#include "common/scene.h"

namespace treeray::testing {

absl::StatusOr<Image> ReferenceRender(const Scene& scene);

}  // namespace treeray::testing
