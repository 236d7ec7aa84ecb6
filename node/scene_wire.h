// Conversion between the scene model (common/scene.h) and the control
// plane's messages (proto/cluster.proto): elements, materials, lights,
// boxes, a frame's settings and a slot's counters. What comes from the wire
// is validated like a scene file: finite numbers, ids in range, every
// error naming the field.
#pragma once

#include "absl/status/statusor.h"
#include "common/interval_tree.h"
#include "common/scene.h"
#include "node/peer_links.h"
#include "node/slot_node.h"
#include "proto/cluster.pb.h"

namespace treeray {

void ToWire(const Vec3& v, wire::Vec3& out);
Vec3 FromWire(const wire::Vec3& v);
void ToWire(const Box& b, wire::Box& out);
absl::StatusOr<Box> FromWire(const wire::Box& b, const char* what);

void ToWire(ElementId id, const Element& e, wire::Element& out);
absl::StatusOr<Element> FromWire(const wire::Element& in, uint32_t element_count, size_t material_count);

void ToWire(const Material& m, wire::Material& out);
absl::StatusOr<Material> FromWire(const wire::Material& in, int index);
void ToWire(const Light& l, wire::Light& out);
absl::StatusOr<Light> FromWire(const wire::Light& in, int index);

// A frame's image size, camera, render settings and recursion mode.
struct FrameSettings {
  ImageSize image;
  CameraSpec camera;
  RenderSettings render;
  RecursionMode mode = RecursionMode::kAccumulate;
};
void ToWire(const FrameSettings& s, wire::RenderSettings& out);
absl::StatusOr<FrameSettings> FromWire(const wire::RenderSettings& in);

void ToWire(const SlotCounters& c, wire::Counters& out);
SlotCounters FromWire(const wire::Counters& in);
void ToWire(Slot from, Slot to, const LinkTraffic& t, wire::LinkTraffic& out);
LinkTraffic FromWire(const wire::LinkTraffic& in);

}  // namespace treeray
