// The scene a model file (.gltf, .glb, .obj) is rendered in when it is
// given to `treeray render` directly: the model as its one object, its
// camera and lights from the file where it has them, and otherwise the
// README's defaults ("Models"): a camera framed on the model's bounds, one
// directional light and ambient.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace treeray {

// The framed camera's vertical field of view, and the default image.
inline constexpr double kFramedVfovDeg = 40;
inline constexpr int kModelImageWidth = 640;
// The default light's colour and the ambient it comes with.
inline constexpr double kDefaultLightColor = 1.0;
inline constexpr double kDefaultAmbient = 0.1;

// What the scene leaves out of the model is said by the scene loader's
// notes (Scene::notes), when the scene is read.
struct ModelScene {
  std::string json;
};

// The scene JSON for the model at `path` (its file name relative to the
// model's folder), `width`×`height` when given (0: the defaults, the
// height following the file camera's aspect ratio where it gives one).
// Errors name the model file.
absl::StatusOr<ModelScene> ModelSceneJson(const std::string& path, int width, int height);

}  // namespace treeray
