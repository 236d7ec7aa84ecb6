#include "node/processor.h"

#include <algorithm>
#include <numeric>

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
    std::shared_ptr<EmbreeDevice> device, std::vector<Element> elements,
    std::vector<ElementId> ids, ShadingContext shading, double ray_reach) {
  if (elements.size() != ids.size() || !std::is_sorted(ids.begin(), ids.end()))
    return absl::InvalidArgumentError("processor: one ascending scene id per element is needed");
  std::unique_ptr<Processor> p(new Processor());
  p->elements_ = std::move(elements);
  p->ids_ = std::move(ids);
  p->shading_ = shading;
  std::vector<ElementId> entries(p->ids_.size());
  std::iota(entries.begin(), entries.end(), 0);
  auto x = ElementIntersector::Build(std::move(device), p->elements_, std::move(entries), p->ids_, ray_reach);
  if (!x.ok()) return x.status();
  p->intersector_ = std::move(x).value();
  return p;
}

const Element& Processor::element(ElementId id) const {
  // Shading asks once per hit; the hit came from this table.
  const auto it = std::lower_bound(ids_.begin(), ids_.end(), id);
  return elements_[static_cast<size_t>(it - ids_.begin())];
}

}  // namespace treeray
