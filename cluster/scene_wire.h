// Conversion between the scene model (common/scene.h) and the control
// plane's messages (proto/cluster.proto): elements, materials, lights,
// boxes, a frame's settings and a slot's counters. What comes from the wire
// is validated like a scene file: finite numbers, ids in range, every
// error naming the field.
#pragma once

#include <functional>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "cluster/frame_counters.h"
#include "cluster/frame_settings.h"
#include "cluster/packets.h"
#include "common/interval_tree.h"
#include "common/scene.h"
#include "proto/cluster.pb.h"

namespace treeray {

void ToWire(const Vec3& v, wire::Vec3& out);
Vec3 FromWire(const wire::Vec3& v);
void ToWire(const Box& b, wire::Box& out);
absl::StatusOr<Box> FromWire(const wire::Box& b, const char* what);

// Elements in one ElementBatch message as placement and edits stream them.
inline constexpr uint32_t kElementsPerBatch = 4096;
// The fewest bytes an element's record takes: a sphere's (flags, one-byte
// id, material and object, its centre and radius as doubles).
inline constexpr uint64_t kMinRecordBytes = 36;

// Elements as packed records, appended one by one and taken as a batch.
class ElementBatchWriter {
 public:
  void Add(ElementId id, const Element& e);
  // One record as another batch held it (DecodeElements gave it).
  void AddRecord(absl::string_view record) {
    records_.append(record.data(), record.size());
    ++count_;
  }
  uint32_t count() const { return count_; }
  size_t bytes() const { return records_.size(); }
  // The batch so far; the writer starts empty again.
  wire::ElementBatch Take();

 private:
  std::string records_;
  uint32_t count_ = 0;
};
// Decodes a batch record by record, checking each like a scene file's
// element (id below `element_count`, material in range, finite geometry,
// radius > 0), and calls add(id, element, its record's bytes) for each;
// an error names the element (or the record, when it is cut short) and
// stops the batch.
absl::Status DecodeElements(
    const wire::ElementBatch& batch, uint32_t element_count, size_t material_count,
    const std::function<absl::Status(ElementId, const Element&, absl::string_view)>& add);

void ToWire(const Material& m, wire::Material& out);
absl::StatusOr<Material> FromWire(const wire::Material& in, int index);
void ToWire(const Light& l, wire::Light& out);
absl::StatusOr<Light> FromWire(const wire::Light& in, int index);

void ToWire(const FrameSettings& s, wire::RenderSettings& out);
absl::StatusOr<FrameSettings> FromWire(const wire::RenderSettings& in);

void ToWire(const SlotCounters& c, wire::Counters& out);
SlotCounters FromWire(const wire::Counters& in);
void ToWire(Slot from, Slot to, const LinkTraffic& t, wire::LinkTraffic& out);
LinkTraffic FromWire(const wire::LinkTraffic& in);

}  // namespace treeray
