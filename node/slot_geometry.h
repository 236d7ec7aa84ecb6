// One tree slot's elements: its own element table (only what the slot
// holds, with each element's scene id), the Embree intersector over them,
// and the shading context. The ray protocol that uses them is RayProtocol (node/ray_protocol.h).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "cluster/frame_counters.h"
#include "common/ray.h"
#include "common/shading.h"
#include "common/slot_intersector.h"

namespace treeray {

class SlotGeometry {
 public:
  // Over every element of `elements` (shared: at N = 1 the scene's own
  // store, else what the slot was given).
  static absl::StatusOr<std::unique_ptr<SlotGeometry>> Create(
      std::shared_ptr<EmbreeDevice> device, std::shared_ptr<const ElementStore> elements,
      ShadingContext shading, double ray_reach = 0);
  // After an edit of `before`: `elements` holds before's entries that
  // `gone` does not mark, in order, then the new ones (SlotEdit::Store).
  // Builds only what the edit added while that stays a small share
  // (common/slot_intersector.h).
  static absl::StatusOr<std::unique_ptr<SlotGeometry>> Edited(
      const SlotGeometry& before, const std::vector<char>& gone,
      std::shared_ptr<const ElementStore> elements, ShadingContext shading);

  const SlotIntersector& intersector() const { return *intersector_; }
  // The element with scene id `id`; an error names the id when this slot
  // does not hold it.
  absl::StatusOr<Element> element(ElementId id) const;
  // The same for a hit this slot's intersector found: read at the hit's
  // entry when that holds the id, else searched by id.
  absl::StatusOr<Element> element(const Hit& h) const {
    if (Holds(h)) return elements_->Get(h.entry);
    return element(h.element);
  }
  // Whether store entry h.entry holds h's element.
  bool Holds(const Hit& h) const {
    return h.entry < elements_->size() && elements_->id(h.entry) == h.element;
  }
  // The store entry holding scene id `id`, if this slot holds it.
  std::optional<size_t> EntryOf(ElementId id) const;
  size_t size() const { return elements_->size(); }
  const ElementStore& elements() const { return *elements_; }
  const std::shared_ptr<const ElementStore>& shared_elements() const { return elements_; }
  const ShadingContext& shading() const { return shading_; }

 private:
  SlotGeometry() = default;
  // The store, its id order and the shading; the intersector is left to the caller.
  static absl::StatusOr<std::unique_ptr<SlotGeometry>> Over(
      std::shared_ptr<const ElementStore> elements, ShadingContext shading);
  std::shared_ptr<const ElementStore> elements_;
  // Store entries in ascending id order; empty when the store already is.
  std::vector<uint32_t> by_id_;
  std::unique_ptr<SlotIntersector> intersector_;
  ShadingContext shading_;
};

}  // namespace treeray
