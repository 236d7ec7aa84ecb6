#include "node/processor.h"

namespace treeray {

void TraceCounters::Add(const TraceCounters& o) {
  for (int i = 0; i < kRayTypeCount; ++i) rays[i] += o.rays[i];
  hits += o.hits;
  misses += o.misses;
  shadow_blocked += o.shadow_blocked;
}

uint64_t TraceCounters::TotalRays() const {
  uint64_t n = 0;
  for (uint64_t r : rays) n += r;
  return n;
}

absl::StatusOr<std::unique_ptr<Processor>> Processor::Create(
    std::shared_ptr<EmbreeDevice> device, const std::vector<Element>& elements,
    std::vector<ElementId> ids, ShadingContext shading) {
  std::unique_ptr<Processor> p(new Processor());
  p->elements_ = &elements;
  p->shading_ = shading;
  auto x = ElementIntersector::Build(std::move(device), elements, std::move(ids));
  if (!x.ok()) return x.status();
  p->intersector_ = std::move(x).value();
  return p;
}

}  // namespace treeray
