// The scene model: what a scene file describes once it is loaded and
// validated (SCENE_FORMAT.md v1). Elements are the unit the tree stores.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "common/element.h"
#include "common/element_store.h"
#include "common/geometry.h"
#include "common/texture.h"

namespace treeray {

struct ImageSize {
  int width = 0;
  int height = 0;
};

struct CameraSpec {
  Vec3 position{0};
  Vec3 look_at{0, 0, -1};
  Vec3 up{0, 1, 0};
  double vfov_deg = 40;
};

struct RenderSettings {
  int max_depth = 5;
  int spp = 1;
  uint32_t seed = 0;
  Vec3 background{0};
  Vec3 ambient{0};
  double min_weight = 0;
};

struct Material {
  std::string name;
  Vec3 diffuse{0.8};
  Vec3 specular{0};
  double shininess = 32;
  Vec3 reflect{0};
  Vec3 transmit{0};
  double ior = 1.5;
  bool fresnel = false;
  Vec3 emission{0};
  // Texture maps (Scene::textures index, kNoTexture = none), sampled at a
  // textured triangle's hit. The base map's linear colour multiplies
  // diffuse, reflect and transmit (glTF's base colour feeds all three);
  // the emission map's multiplies emission.
  uint32_t base_map = kNoTexture;
  uint32_t emission_map = kNoTexture;
  // MTL's map_Kd tints Kd alone: its reflect and transmit come from Ks and Tf.
  bool base_map_diffuse_only = false;
  // Each map's change of the triangle's texture coordinates before it is
  // sampled (glTF's KHR_texture_transform; identity: none).
  UvTransform base_uv{};
  UvTransform emission_uv{};

  bool HasMaps() const { return base_map != kNoTexture || emission_map != kNoTexture; }
  bool HasDirectLighting() const { return diffuse != Vec3(0) || specular != Vec3(0); }
};

enum class Falloff : uint8_t { kNone, kInverseSquare };

struct Light {
  enum class Type : uint8_t { kPoint, kDirectional, kQuad };
  Type type = Type::kPoint;
  Vec3 color{1};
  Falloff falloff = Falloff::kNone;
  Vec3 position{0};                    // point
  Vec3 direction{0};                   // directional: the way the light travels (unit)
  Vec3 corner{0}, edge1{0}, edge2{0};  // quad
  int samples = 16;                    // quad
};

// An object of the file; its elements are contiguous. Its name, if the
// file gave one, is in Scene::object_names.
struct ObjectInfo {
  ElementId first = 0;
  uint32_t count = 0;
  uint32_t degenerate_dropped = 0;
};

struct Scene {
  ImageSize image;
  CameraSpec camera;
  RenderSettings render;
  std::vector<Material> materials;  // index 0 is the default material
  std::vector<Light> lights;
  TextureSet textures;  // what materials' maps name; shared, never changed once loaded
  std::vector<ObjectInfo> objects;
  // The names the file gave, by object index. A big scene's objects mostly
  // have none (a million spheres), and a name field in every ObjectInfo
  // would cost 32 bytes each.
  absl::flat_hash_map<uint32_t, std::string> object_names;
  ElementStore elements;  // index = element id (file order)
  // What the file's models have that treeray leaves out (a texture, a
  // spot light's cone), one line each with the object's JSON path: for
  // the load report.
  std::vector<std::string> notes;

  // The name of objects[i], empty when it has none.
  std::string_view ObjectName(size_t i) const;
  uint64_t DegenerateDropped() const;
  bool HasTransmission() const;
  Box Bounds() const;
};

// A bound on |origin| + t of every ray of a scene made camera-relative by
// Recenter(origin): rays start at the camera (the origin) or on an
// element, and end on one. From the world bounds of the elements, so that
// a scene streamed past the coordinator gets the same number as one held.
double RayReach(const Box& world_bounds, Vec3 origin);

// Translates every position of the scene by -origin (in double), so that
// geometry far from the world origin is stored relative to a nearby one.
void Recenter(Scene& scene, Vec3 origin);

}  // namespace treeray
