// One tree slot's tracer: the elements the slot holds, their intersector,
// and the step that takes a ray that has reached this node and produces
// its contribution and the rays it spawns.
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

// What tracing one ray gave.
struct TraceStep {
  // Radiance rays: the local radiance at the hit (unweighted), or the
  // background on a miss. Shadow rays: factor if unblocked, else 0.
  Vec3 radiance{0};
  std::vector<RayWork> spawned;  // secondary rays, in a fixed order
};

class Processor {
 public:
  // `elements` is the scene's element table (ids index it); the processor
  // traces against `ids` only. `elements` must outlive the processor.
  static absl::StatusOr<std::unique_ptr<Processor>> Create(
      std::shared_ptr<EmbreeDevice> device, const std::vector<Element>& elements,
      std::vector<ElementId> ids, ShadingContext shading);

  // Traces `ray` against this node's elements, shading a radiance ray's
  // nearest hit. Valid as the final answer when this node's elements are
  // all a ray can meet (one slot holding the scene).
  void Trace(const RayWork& ray, TraceStep& step, TraceCounters& counters) const;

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
