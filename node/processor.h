// One tree slot's elements: the element table it refers to, the Embree
// intersector over exactly the elements the slot holds, and the shading
// context. The ray protocol that uses them is SlotNode (node/slot_node.h).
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
  // `elements` is the scene's element table (ids index it); the processor
  // traces against `ids` only. `elements` must outlive the processor.
  static absl::StatusOr<std::unique_ptr<Processor>> Create(
      std::shared_ptr<EmbreeDevice> device, const std::vector<Element>& elements,
      std::vector<ElementId> ids, ShadingContext shading);

  const ElementIntersector& intersector() const { return *intersector_; }
  const Element& element(ElementId id) const { return (*elements_)[id]; }
  const ShadingContext& shading() const { return shading_; }

 private:
  Processor() = default;
  const std::vector<Element>* elements_ = nullptr;
  std::unique_ptr<ElementIntersector> intersector_;
  ShadingContext shading_;
};

}  // namespace treeray
