// One scene element as a value: what the exact tests and the shading
// read. Stores keep elements compactly (common/element_store.h) and make
// these on demand.
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "common/geometry.h"

namespace treeray {

using ElementId = uint32_t;
using MaterialId = uint32_t;
// A texture coordinate as a model stores it (glTF TEXCOORD_0: floats;
// (0, 0) is the image's top-left corner).
using TexCoord = std::array<float, 2>;
// No element: a ray that leaves no surface, or a search with no hit yet.
inline constexpr ElementId kNoElement = 0xFFFFFFFFu;

enum class ElementKind : uint8_t { kTriangle, kSphere, kBox };

// One sphere, one box or one triangle. Triangle vertices are already
// transformed; `flip_normal` marks triangles of meshes whose transform has
// a negative determinant, so that the geometric normal keeps the outside.
struct Element {
  ElementKind kind = ElementKind::kTriangle;
  bool smooth = false;
  bool flip_normal = false;
  MaterialId material = 0;
  uint32_t object = 0;      // index into Scene::objects
  std::array<Vec3, 3> v{};  // triangle: vertices; sphere: v[0] centre; box: v[0] min, v[1] max
  double radius = 0;        // sphere
  std::array<Vec3, 3> n{};  // smooth triangle: unit vertex normals (zero = none)
  // Triangle of a textured model: its corners' texture coordinates.
  bool has_uv = false;
  std::array<TexCoord, 3> uv{};

  Box Bounds() const;
  // Every position moved by `offset` (as ElementStore::Translate moves them).
  void Translate(const Vec3& offset);
  std::string ToString() const;
};

}  // namespace treeray
