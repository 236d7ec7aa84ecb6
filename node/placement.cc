#include "node/placement.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "common/interval_rules.h"
#include "node/scene_wire.h"

namespace treeray {

SlotPlacement::SlotPlacement(Limits limits)
    : limits_(limits), state_(std::make_unique<SlotState>(limits.slot, limits.slot_count)) {}

absl::Status SlotPlacement::Add(const wire::ElementBatch& batch) {
  return DecodeElements(batch, limits_.element_count, limits_.materials, [this](ElementId id, const Element& e) {
    boxes_.push_back({id, PaddedBox(e.Bounds())});
    builder_->Add(id, e);
    return absl::OkStatus();
  });
}

absl::Status SlotPlacement::Balance() {
  builder_.reset();  // the vertex map is needed only while elements arrive
  given_->ShrinkToFit();
  by_id_.resize(given_->size());
  std::iota(by_id_.begin(), by_id_.end(), 0u);
  const ElementStore& g = *given_;
  std::sort(by_id_.begin(), by_id_.end(), [&g](uint32_t a, uint32_t b) { return g.id(a) < g.id(b); });
  for (size_t i = 1; i < by_id_.size(); ++i)
    if (g.id(by_id_[i]) == g.id(by_id_[i - 1]))
      return absl::InvalidArgumentError(absl::StrCat("element ", g.id(by_id_[i]), " given twice"));
  BatchSplit split = BalanceBatchStep(*state_, std::move(boxes_), limits_.capacity, limits_.slot_count);
  std::vector<TreeElement>().swap(boxes_);
  for (int side = 0; side < 2; ++side) {
    to_child_[side].reserve(split.to_child[side].size());
    for (const TreeElement& te : split.to_child[side]) to_child_[side].push_back(te.id);
    std::vector<TreeElement>().swap(split.to_child[side]);
  }
  return absl::OkStatus();
}

uint32_t SlotPlacement::Find(ElementId id) const {
  const ElementStore& g = *given_;
  return *std::lower_bound(by_id_.begin(), by_id_.end(), id, [&g](uint32_t e, ElementId v) { return g.id(e) < v; });
}

void SlotPlacement::ToWireElement(ElementId id, ElementBatchWriter& out) const { out.Add(id, given_->Get(Find(id))); }

absl::StatusOr<std::shared_ptr<const Processor>> SlotPlacement::Build(const std::shared_ptr<EmbreeDevice>& device,
                                                                      const ShadingContext& shading,
                                                                      double ray_reach) {
  std::shared_ptr<ElementStore> mine;
  if (!HasChild(kLeftSide) && !HasChild(kRightSide)) {
    // A slot with no children keeps all it was given: the store is its own.
    mine = std::move(given_);
    std::vector<uint32_t>().swap(by_id_);
  } else {
    // Children's shares are still streamed from `given_`: copy out this
    // slot's, in id order, sharing vertices again.
    std::vector<ElementId> ids;
    ids.reserve(state_->size());
    for (const auto& [id, box] : state_->elements()) ids.push_back(id);
    std::sort(ids.begin(), ids.end());
    mine = std::make_shared<ElementStore>();
    VertexSharingBuilder b(*mine);
    for (ElementId id : ids) b.Add(id, given_->Get(Find(id)));
    mine->ShrinkToFit();
  }
  auto proc = Processor::Create(device, std::move(mine), shading, ray_reach);
  if (!proc.ok()) return proc.status();
  return std::shared_ptr<const Processor>(*std::move(proc));
}

absl::StatusOr<std::shared_ptr<const Processor>> SlotPlacement::KeepWhole(
    std::shared_ptr<const ElementStore> elements, size_t materials, const std::shared_ptr<EmbreeDevice>& device,
    const ShadingContext& shading, double ray_reach, wire::SlotSummary& out) {
  Box c;
  for (size_t i = 0; i < elements->size(); ++i) {
    if (elements->material(i) >= materials)
      return absl::InvalidArgumentError(absl::StrCat("element ", elements->id(i), ": material ",
                                                     elements->material(i), " out of range (", materials, ")"));
    c.Extend(PaddedBox(elements->Bounds(i)));  // the C box SlotState would hold
  }
  out.set_slot(kRootSlot);
  ToWire(c, *out.mutable_c_box());
  ToWire(c, *out.mutable_subtree_box());
  out.set_elements(elements->size());
  auto proc = Processor::Create(device, std::move(elements), shading, ray_reach);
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
