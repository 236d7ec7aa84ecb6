#include "cli/model_scene.h"

#include <cmath>
#include <filesystem>
#include <limits>
#include <nlohmann/json.hpp>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/model_loader.h"
#include "common/status_macros.h"

namespace treeray {
namespace {

using Json = nlohmann::json;

Json ToJson(const Vec3& v) { return Json::array({v.x, v.y, v.z}); }

// The bounds of every placed vertex of the model's triangles.
Box ModelBounds(const Model& m) {
  Box b;
  for (const ModelInstance& inst : m.instances) {
    const ModelMesh& mesh = m.meshes[inst.mesh];
    for (const MeshTriangle& t : mesh.data.triangles)
      for (uint32_t v : t.v) b.Extend(Vec3(inst.transform * glm::dvec4(mesh.data.positions[v], 1)));
  }
  return b;
}

}  // namespace

absl::StatusOr<ModelScene> ModelSceneJson(const std::string& path, int width, int height) {
  const std::filesystem::path file(path);
  const std::string dir = file.parent_path().string();
  TR_ASSIGN_OR_RETURN(
      Model model,
      LoadModel(
          path,
          [&dir](const std::string& name) -> absl::StatusOr<std::string> {
            return (std::filesystem::path(dir) / name).string();
          },
          ModelReadOptions{.maps = false}));  // framing needs no image: the scene reads them
  const Box bounds = ModelBounds(model);
  if (bounds.Empty())
    return absl::InvalidArgumentError(absl::StrCat(path, ": the model has no triangles to render"));

  const double file_aspect = model.camera ? model.camera->aspect : 0;
  const int w = width > 0 ? width : kModelImageWidth;
  const int h =
      height > 0 ? height
                 : static_cast<int>(std::lround(w / (file_aspect > 0 ? file_aspect : 4.0 / 3.0)));
  Json scene;
  scene["image"] = {{"width", w}, {"height", std::max(1, h)}};

  CameraSpec cam;
  if (model.camera) {
    cam = model.camera->spec;
  } else {
    // Framed: from +z (glTF's front) towards the bounds' centre, far enough
    // that the bounding sphere fits the narrower of the two fields of view.
    const Vec3 centre = bounds.Center();
    const double radius = 0.5 * glm::length(bounds.hi - bounds.lo);
    const double aspect = static_cast<double>(w) / std::max(1, h);
    const double half_v = 0.5 * kFramedVfovDeg * M_PI / 180;
    const double half_h = std::atan(std::tan(half_v) * aspect);
    const double distance = 1.1 * radius / std::sin(std::min(half_v, half_h));
    cam.position = centre + Vec3(0, 0, distance > 0 ? distance : 1);
    cam.look_at = centre;
    cam.up = Vec3(0, 1, 0);
    cam.vfov_deg = kFramedVfovDeg;
  }
  scene["camera"] = {{"position", ToJson(cam.position)},
                     {"look_at", ToJson(cam.look_at)},
                     {"up", ToJson(cam.up)},
                     {"vfov_deg", cam.vfov_deg}};

  Json lights = Json::array();
  for (const Light& l : model.lights) {
    if (l.type == Light::Type::kDirectional)
      lights.push_back({{"type", "directional"},
                        {"direction", ToJson(l.direction)},
                        {"color", ToJson(l.color)}});
    else
      lights.push_back({{"type", "point"},
                        {"position", ToJson(l.position)},
                        {"color", ToJson(l.color)},
                        {"falloff", "inverse_square"}});
  }
  if (model.lights.empty()) {
    // A key light over the camera's left shoulder, and ambient so that
    // what it leaves in shadow is not black.
    const Vec3 f = glm::normalize(cam.look_at - cam.position);
    const Vec3 r = glm::normalize(glm::cross(f, cam.up));
    const Vec3 u = glm::cross(r, f);
    lights.push_back({{"type", "directional"},
                      {"direction", ToJson(glm::normalize(f - 0.6 * u + 0.4 * r))},
                      {"color", ToJson(Vec3(kDefaultLightColor))}});
    scene["render"] = {{"ambient", ToJson(Vec3(kDefaultAmbient))}};
  }
  scene["lights"] = std::move(lights);
  const bool obj = absl::EndsWith(absl::AsciiStrToLower(path), ".obj");
  scene["objects"] =
      Json::array({{{"type", obj ? "obj" : "gltf"}, {"file", file.filename().string()}}});
  return ModelScene{scene.dump(2)};
}

}  // namespace treeray
