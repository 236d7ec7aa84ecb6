#include "common/slot_intersector.h"

#include <numeric>

#include "absl/strings/str_cat.h"

namespace treeray {

absl::StatusOr<std::unique_ptr<SlotIntersector>> SlotIntersector::Build(
    std::shared_ptr<EmbreeDevice> device, const ElementStore& store, double ray_reach) {
  std::vector<uint32_t> entries(store.size());
  std::iota(entries.begin(), entries.end(), 0u);
  auto base = ElementIntersector::Build(device, store, std::move(entries), ray_reach);
  if (!base.ok()) return base.status();
  std::unique_ptr<SlotIntersector> x(new SlotIntersector());
  x->device_ = std::move(device);
  x->store_ = &store;
  x->requested_reach_ = ray_reach;
  x->ray_reach_ = (*base)->ray_reach();
  x->base_ = *std::move(base);
  x->base_live_ = store.size();
  x->built_ = store.size();
  return x;
}

absl::StatusOr<std::unique_ptr<SlotIntersector>> SlotIntersector::Edited(
    const SlotIntersector& before, const std::vector<char>& gone, const ElementStore& store) {
  const size_t n_before = before.store_->size();
  if (!gone.empty() && gone.size() != n_before)
    return absl::InvalidArgumentError(absl::StrCat("slot intersector: ", gone.size(),
                                                   " removal flags for ", n_before, " entries"));
  // Where each entry of before's store is now: kept ones keep their order.
  std::vector<uint32_t> step(n_before);
  uint32_t kept = 0;
  for (size_t i = 0; i < n_before; ++i)
    step[i] = !gone.empty() && gone[i] ? EntryView::kGone : kept++;
  if (store.size() < kept)
    return absl::InvalidArgumentError(absl::StrCat("slot intersector: the edited store has ",
                                                   store.size(), " entries, fewer than the ", kept,
                                                   " kept"));
  const size_t base_size = before.base_->size();
  auto current = std::make_shared<std::vector<uint32_t>>(base_size);
  std::vector<char> in_base(store.size(), 0);
  size_t live = 0;
  bool identity = true;
  for (size_t j = 0; j < base_size; ++j) {
    const uint32_t was =
        before.current_ == nullptr ? static_cast<uint32_t>(j) : (*before.current_)[j];
    const uint32_t now = was == EntryView::kGone ? EntryView::kGone : step[was];
    (*current)[j] = now;
    identity = identity && now == j;
    if (now != EntryView::kGone) in_base[now] = 1, ++live;
  }
  std::vector<uint32_t> added;
  for (uint32_t i = 0; i < store.size(); ++i)
    if (!in_base[i]) added.push_back(i);
  // A reach derived from the elements is what a whole build over this
  // store would derive; margins made for less could miss candidates.
  double reach = before.requested_reach_;
  if (reach == 0) {
    Box all;
    for (uint32_t i : added) all.Extend(store.Bounds(i));
    const double derived =
        all.Empty() ? 0 : 3 * std::max(MaxAbsComponent(all.lo), MaxAbsComponent(all.hi));
    if (before.base_->size() == 0 || derived > before.ray_reach_)
      return Build(before.device_, store, 0);
    reach = before.ray_reach_;
  }
  const double share = kRebuildShare;
  if (static_cast<double>(added.size()) > share * static_cast<double>(store.size()) ||
      static_cast<double>(base_size - live) > share * static_cast<double>(base_size))
    return Build(before.device_, store, before.requested_reach_);

  std::unique_ptr<SlotIntersector> x(new SlotIntersector());
  x->device_ = before.device_;
  x->store_ = &store;
  x->requested_reach_ = before.requested_reach_;
  x->ray_reach_ = reach;
  x->base_ = before.base_;
  if (!identity) x->current_ = std::move(current);
  x->base_live_ = live;
  x->built_ = added.size();
  if (!added.empty()) {
    auto delta = ElementIntersector::Build(x->device_, store, std::move(added), x->ray_reach_);
    if (!delta.ok()) return delta.status();
    x->delta_ = *std::move(delta);
  }
  return x;
}

Box SlotIntersector::bounds() const {
  Box b = base_->bounds();
  if (delta_ != nullptr) b.Extend(delta_->bounds());
  return b;
}

Hit SlotIntersector::Nearest(const RaySegment& ray, double best_t, ElementId best) const {
  Hit h = base_->Nearest(ray, best_t, best, BaseView());
  if (delta_ == nullptr) return h;
  if (h.valid()) best_t = h.t, best = h.element;
  const Hit d = delta_->Nearest(ray, best_t, best, {store_, nullptr});
  return d.valid() ? d : h;
}

bool SlotIntersector::Occluded(const RaySegment& ray) const {
  return base_->Occluded(ray, BaseView()) ||
         (delta_ != nullptr && delta_->Occluded(ray, {store_, nullptr}));
}

void SlotIntersector::NearestPacket(const RaySegment* rays, size_t n, const double* best_t,
                                    const ElementId* best, Hit* out, bool coherent) const {
  base_->NearestPacket(rays, n, best_t, best, out, coherent, BaseView());
  if (delta_ == nullptr) return;
  double t[kPacket];
  ElementId id[kPacket];
  Hit d[kPacket];
  for (size_t k = 0; k < n; ++k) {
    t[k] = out[k].valid() ? out[k].t : best_t[k];
    id[k] = out[k].valid() ? out[k].element : best[k];
  }
  delta_->NearestPacket(rays, n, t, id, d, coherent, {store_, nullptr});
  for (size_t k = 0; k < n; ++k)
    if (d[k].valid()) out[k] = d[k];
}

void SlotIntersector::OccludedPacket(const RaySegment* rays, size_t n, bool* blocked) const {
  base_->OccludedPacket(rays, n, blocked, BaseView());
  if (delta_ == nullptr) return;
  // Only the rays the whole build let through go on.
  RaySegment open[kPacket];
  size_t at[kPacket];
  size_t m = 0;
  for (size_t k = 0; k < n; ++k)
    if (!blocked[k]) open[m] = rays[k], at[m++] = k;
  if (m == 0) return;
  bool b[kPacket];
  delta_->OccludedPacket(open, m, b, {store_, nullptr});
  for (size_t k = 0; k < m; ++k) blocked[at[k]] = b[k];
}

}  // namespace treeray
