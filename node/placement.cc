#include "node/placement.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/interval_rules.h"
#include "node/scene_wire.h"

namespace treeray {

SlotPlacement::SlotPlacement(Limits limits)
    : limits_(limits), state_(std::make_unique<SlotState>(limits.slot, limits.slot_count)) {}

absl::Status SlotPlacement::Add(const wire::ElementBatch& batch) {
  for (const wire::Element& m : batch.elements()) {
    auto e = FromWire(m, limits_.element_count, limits_.materials);
    if (!e.ok()) return e.status();
    boxes_.push_back({m.id(), PaddedBox(e->Bounds())});
    given_.emplace_back(m.id(), *e);
  }
  return absl::OkStatus();
}

absl::Status SlotPlacement::Balance() {
  std::sort(given_.begin(), given_.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (size_t i = 1; i < given_.size(); ++i)
    if (given_[i].first == given_[i - 1].first)
      return absl::InvalidArgumentError(absl::StrCat("element ", given_[i].first, " given twice"));
  split_ = BalanceBatchStep(*state_, std::move(boxes_), limits_.capacity, limits_.slot_count);
  boxes_.clear();
  return absl::OkStatus();
}

const Element& SlotPlacement::Find(ElementId id) const {
  return std::lower_bound(given_.begin(), given_.end(), id, [](const auto& a, ElementId v) { return a.first < v; })
      ->second;
}

void SlotPlacement::ToWireElement(ElementId id, wire::ElementBatch& out) const {
  ToWire(id, Find(id), *out.add_elements());
}

absl::StatusOr<std::shared_ptr<const Processor>> SlotPlacement::Build(const std::shared_ptr<EmbreeDevice>& device,
                                                                      const ShadingContext& shading,
                                                                      double ray_reach) {
  std::vector<ElementId> ids;
  ids.reserve(state_->size());
  for (const auto& [id, box] : state_->elements()) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  std::vector<Element> mine;
  mine.reserve(ids.size());
  for (ElementId id : ids) mine.push_back(Find(id));
  // Children's shares are still being streamed from `given_` otherwise.
  if (!HasChild(kLeftSide) && !HasChild(kRightSide)) std::vector<std::pair<ElementId, Element>>().swap(given_);
  auto proc = Processor::Create(device, std::move(mine), std::move(ids), shading, ray_reach);
  if (!proc.ok()) return proc.status();
  return std::shared_ptr<const Processor>(*std::move(proc));
}

void SlotPlacement::Summarize(wire::SlotSummary& own) const {
  own.set_slot(limits_.slot);
  ToWire(state_->size() > 0 ? state_->CBox() : Box(), *own.mutable_c_box());
  ToWire(state_->SubtreeBox(), *own.mutable_subtree_box());
  own.set_elements(state_->size());
}

}  // namespace treeray
