#include "common/scene.h"

#include "absl/strings/str_format.h"

namespace treeray {

Box Element::Bounds() const {
  Box b;
  switch (kind) {
    case ElementKind::kTriangle:
      for (const Vec3& p : v) b.Extend(p);
      break;
    case ElementKind::kSphere:
      b.lo = v[0] - Vec3(radius);
      b.hi = v[0] + Vec3(radius);
      break;
    case ElementKind::kBox:
      b.lo = v[0];
      b.hi = v[1];
      break;
  }
  return b;
}

std::string Element::ToString() const {
  switch (kind) {
    case ElementKind::kTriangle:
      return absl::StrFormat("Triangle{%s %s %s%s}", treeray::ToString(v[0]),
                             treeray::ToString(v[1]), treeray::ToString(v[2]),
                             smooth ? " smooth" : "");
    case ElementKind::kSphere:
      return absl::StrFormat("Sphere{%s r=%.9g}", treeray::ToString(v[0]), radius);
    case ElementKind::kBox:
      return absl::StrFormat("Box{%s %s}", treeray::ToString(v[0]), treeray::ToString(v[1]));
  }
  return "Element{?}";
}

std::string_view Scene::ObjectName(size_t i) const {
  auto it = object_names.find(static_cast<uint32_t>(i));
  return it == object_names.end() ? std::string_view() : std::string_view(it->second);
}

uint64_t Scene::DegenerateDropped() const {
  uint64_t n = 0;
  for (const ObjectInfo& o : objects) n += o.degenerate_dropped;
  return n;
}

bool Scene::HasTransmission() const {
  for (const Material& m : materials)
    if (m.transmit != Vec3(0)) return true;
  return false;
}

Box Scene::Bounds() const {
  Box b;
  for (size_t i = 0; i < elements.size(); ++i) b.Extend(elements.Bounds(i));
  return b;
}

double RayReach(const Box& world_bounds, Vec3 origin) {
  if (world_bounds.Empty()) return 0;
  return 3 * std::max(MaxAbsComponent(world_bounds.lo - origin),
                      MaxAbsComponent(world_bounds.hi - origin));
}

void Recenter(Scene& scene, Vec3 origin) {
  scene.camera.position -= origin;
  scene.camera.look_at -= origin;
  for (Light& l : scene.lights) {
    l.position -= origin;
    l.corner -= origin;
  }
  scene.elements.Translate(-origin);
}

}  // namespace treeray
