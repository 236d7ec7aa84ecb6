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

void Processor::Trace(const RayWork& ray, TraceStep& step, TraceCounters& counters) const {
  step.spawned.clear();
  ++counters.rays[static_cast<int>(ray.type)];
  const RayQuery q{ray.origin, ray.dir, ray.tmin, ray.tmax, ray.skip};
  if (ray.type == RayType::kShadow) {
    const bool blocked = intersector_->Occluded(q);
    counters.shadow_blocked += blocked;
    step.radiance = blocked ? Vec3(0) : ray.factor;
    return;
  }
  const Hit hit = intersector_->Nearest(q);
  if (!hit.valid()) {
    ++counters.misses;
    step.radiance = shading_.settings.background;
    return;
  }
  ++counters.hits;
  step.radiance = Shade(shading_, ray, (*elements_)[hit.element], hit, step.spawned);
}

}  // namespace treeray
