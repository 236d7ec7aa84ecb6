// A slot's nearest-hit and any-hit queries across its edits: the BVH of its
// last whole build, kept with its entries mapped to the slot's store now
// (removed ones masked, kept ones read with their ids now), plus one small
// BVH over what was added since. An edit builds only the geometry it
// changed, not the slot; an edit whose additions or removals since the
// last whole build pass a share of the slot (kRebuildShare) builds whole
// again, so the masked and the added stay a bounded cost per ray.
//
// Every layer proposes every element the exact ray meets and the double
// test decides in (t, id) order across them (common/intersector.h), so a
// hit is the same as a whole build over the same store gives, bit for bit.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "common/intersector.h"

namespace treeray {

class SlotIntersector {
 public:
  static constexpr size_t kPacket = ElementIntersector::kPacket;
  // An edit builds whole when its additions since the last whole build
  // pass this share of the store, or its removals this share of that build.
  static constexpr double kRebuildShare = 0.25;

  // Over every entry of `store`, which must outlive the result (see
  // ElementIntersector::Build for `ray_reach`).
  static absl::StatusOr<std::unique_ptr<SlotIntersector>> Build(
      std::shared_ptr<EmbreeDevice> device, const ElementStore& store, double ray_reach);
  // After an edit: `store` holds `before`'s entries that `gone` does not
  // mark (one flag per entry of before's store; empty: none), in order and
  // with their geometry as it was, then the new ones. Shares `before`'s
  // whole build where the edit allows and its margins still cover the rays
  // (a reach derived from the elements that grew builds whole).
  static absl::StatusOr<std::unique_ptr<SlotIntersector>> Edited(const SlotIntersector& before,
                                                                 const std::vector<char>& gone,
                                                                 const ElementStore& store);

  Hit Nearest(const RaySegment& ray, double best_t = kInfinity, ElementId best = kNoElement) const;
  bool Occluded(const RaySegment& ray) const;
  void NearestPacket(const RaySegment* rays, size_t n, const double* best_t, const ElementId* best,
                     Hit* out, bool coherent) const;
  void OccludedPacket(const RaySegment* rays, size_t n, bool* blocked) const;

  // Entries of the store queried.
  size_t size() const { return store_->size(); }
  // Covers every element held (and maybe some removed since the last whole build).
  Box bounds() const;
  // Whether the last build was whole, and how many entries it built. (The
  // whole build itself is not handed out: after an edit the store it was
  // built over may be gone, and only this class queries it against the
  // store now.)
  bool whole() const { return delta_ == nullptr && current_ == nullptr; }
  size_t built() const { return built_; }

 private:
  SlotIntersector() = default;
  EntryView BaseView() const { return {store_, current_ == nullptr ? nullptr : current_->data()}; }

  std::shared_ptr<EmbreeDevice> device_;
  const ElementStore* store_ = nullptr;
  double requested_reach_ = 0;  // as given to Build: 0 = derived from the elements
  double ray_reach_ = 0;        // the whole build's margins were made for this
  std::shared_ptr<const ElementIntersector> base_;
  // base_'s entry -> store_'s entry (EntryView::kGone); null: the same.
  std::shared_ptr<const std::vector<uint32_t>> current_;
  size_t base_live_ = 0;
  // Over the store's entries that base_ does not cover; null when none.
  std::unique_ptr<ElementIntersector> delta_;
  size_t built_ = 0;
};

}  // namespace treeray
