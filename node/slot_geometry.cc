#include "node/slot_geometry.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"

namespace treeray {

absl::StatusOr<std::unique_ptr<SlotGeometry>> SlotGeometry::Over(
    std::shared_ptr<const ElementStore> elements, ShadingContext shading) {
  if (elements == nullptr) return absl::InvalidArgumentError("processor: no element store");
  std::unique_ptr<SlotGeometry> p(new SlotGeometry());
  p->elements_ = std::move(elements);
  p->shading_ = shading;
  const ElementStore& st = *p->elements_;
  bool ascending = true;
  for (size_t i = 1; i < st.size() && ascending; ++i) ascending = st.id(i - 1) < st.id(i);
  if (!ascending) {
    p->by_id_.resize(st.size());
    std::iota(p->by_id_.begin(), p->by_id_.end(), 0u);
    std::sort(p->by_id_.begin(), p->by_id_.end(),
              [&st](uint32_t a, uint32_t b) { return st.id(a) < st.id(b); });
    for (size_t i = 1; i < p->by_id_.size(); ++i)
      if (st.id(p->by_id_[i]) == st.id(p->by_id_[i - 1]))
        return absl::InvalidArgumentError(
            absl::StrCat("processor: element ", st.id(p->by_id_[i]), " held twice"));
  }
  return p;
}

absl::StatusOr<std::unique_ptr<SlotGeometry>> SlotGeometry::Create(
    std::shared_ptr<EmbreeDevice> device, std::shared_ptr<const ElementStore> elements,
    ShadingContext shading, double ray_reach) {
  auto p = Over(std::move(elements), shading);
  if (!p.ok()) return p.status();
  auto x = SlotIntersector::Build(std::move(device), *(*p)->elements_, ray_reach);
  if (!x.ok()) return x.status();
  (*p)->intersector_ = *std::move(x);
  return p;
}

absl::StatusOr<std::unique_ptr<SlotGeometry>> SlotGeometry::Edited(
    const SlotGeometry& before, const std::vector<char>& gone,
    std::shared_ptr<const ElementStore> elements, ShadingContext shading) {
  auto p = Over(std::move(elements), shading);
  if (!p.ok()) return p.status();
  auto x = SlotIntersector::Edited(*before.intersector_, gone, *(*p)->elements_);
  if (!x.ok()) return x.status();
  (*p)->intersector_ = *std::move(x);
  return p;
}

std::optional<size_t> SlotGeometry::EntryOf(ElementId id) const {
  const ElementStore& st = *elements_;
  auto id_at = [&](size_t i) { return st.id(by_id_.empty() ? i : by_id_[i]); };
  // Ids are mostly contiguous (one slot holding the scene, a share of one
  // mesh): the position id - first id is tried before a search, which
  // costs some twenty cache misses in a store of a million.
  if (st.size() > 0 && id >= id_at(0)) {
    const size_t guess = id - id_at(0);
    if (guess < st.size() && id_at(guess) == id) return by_id_.empty() ? guess : by_id_[guess];
  }
  size_t lo = 0, hi = st.size();  // the first entry whose id is >= id
  while (lo < hi) {
    const size_t mid = (lo + hi) / 2;
    if (id_at(mid) < id)
      lo = mid + 1;
    else
      hi = mid;
  }
  if (lo == st.size() || id_at(lo) != id) return std::nullopt;
  return by_id_.empty() ? lo : by_id_[lo];
}

absl::StatusOr<Element> SlotGeometry::element(ElementId id) const {
  const std::optional<size_t> entry = EntryOf(id);
  if (!entry) return absl::InvalidArgumentError(absl::StrCat("element ", id, " is not held here"));
  return elements_->Get(*entry);
}

}  // namespace treeray
