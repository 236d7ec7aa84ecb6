// One tree slot's elements: its own element table (only what the slot
// holds, with each element's scene id), the Embree intersector over them,
// and the shading context. The ray protocol that uses them is SlotNode (node/slot_node.h).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "common/intersector.h"
#include "common/ray.h"
#include "common/shading.h"

namespace treeray {

// Counters a processor keeps while tracing; summed across workers.
struct TraceCounters {
  std::array<uint64_t, kRayTypeCount> rays{};  // traced, by type
  uint64_t hits = 0;
  uint64_t misses = 0;
  uint64_t shadow_blocked = 0;

  void Add(const TraceCounters& o);
  uint64_t TotalRays() const;
};

class Processor {
 public:
  // `elements[i]` is scene element `ids[i]`; `ids` ascending.
  static absl::StatusOr<std::unique_ptr<Processor>> Create(
      std::shared_ptr<EmbreeDevice> device, std::vector<Element> elements,
      std::vector<ElementId> ids, ShadingContext shading, double ray_reach = 0);

  const ElementIntersector& intersector() const { return *intersector_; }
  // The element with scene id `id`, which this slot holds.
  const Element& element(ElementId id) const;
  size_t size() const { return ids_.size(); }
  const ShadingContext& shading() const { return shading_; }

 private:
  Processor() = default;
  std::vector<Element> elements_;
  std::vector<ElementId> ids_;
  std::unique_ptr<ElementIntersector> intersector_;
  ShadingContext shading_;
};

}  // namespace treeray
