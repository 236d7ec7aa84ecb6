#include "node/placement.h"

#include <algorithm>
#include <optional>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "cluster/share_bytes.h"
#include "common/interval_rules.h"
#include "common/status_macros.h"

namespace treeray {

SlotPlacement::SlotPlacement(Limits limits, SendFn send)
    : limits_(limits),
      send_(std::move(send)),
      axis_(DividingAxis(limits.slot)),
      state_(std::make_unique<SlotState>(limits.slot, limits.slot_count)) {}

absl::Status SlotPlacement::Add(const wire::ElementBatch& batch) {
  if (seen_.empty()) seen_.resize(limits_.element_count);
  absl::Status st = DecodeElements(
      batch, limits_.element_count, limits_.materials,
      [&](ElementId id, const Element& e, absl::string_view record) {
        if (seen_[id])
          return absl::InvalidArgumentError(absl::StrCat("element ", id, " given twice"));
        seen_[id] = true;
        ++received_;
        const Box box = PaddedBox(e.Bounds());
        const int side = SplitSide(limits_.split, AxisInterval(box, axis_));
        if (side < 0) {
          builder_->Add(id, e);
          return CheckKeeps();
        }
        out_[side].AddRecord(record);
        sent_box_[side].Extend(box);
        ++sent_[side];
        if (out_[side].count() >= kElementsPerBatch && !Send(side)) return ChildStopped(side);
        return absl::OkStatus();
      });
  return st;
}

bool SlotPlacement::Send(int side) { return send_(side, out_[side].Take()); }

absl::Status SlotPlacement::CheckKeeps() const {
  const uint64_t limit = limits_.keep_bytes;
  const uint64_t count = kept_->size();
  if (limit == 0 || count <= limit / kKeptBytesPerElement) return absl::OkStatus();
  const uint64_t need = count * kKeptBytesPerElement;
  return absl::ResourceExhaustedError(absl::StrCat(
      "does not fit: its share reached ", count, " elements, about ", need, " bytes (",
      kKeptBytesPerElement, " per element), and it has ", limit,
      " for its share (--memory less the placement window and a slot's fixed part): ", need - limit,
      " bytes short"));
}

absl::Status SlotPlacement::Finish() {
  builder_.reset();  // the vertex map is needed only while elements arrive
  std::vector<bool>().swap(seen_);
  std::vector<uint32_t> held;
  if (Balances()) {
    held = MoveCandidates();
    // The candidates' boxes one by one, the rest as one hull.
    std::vector<char> is_held(kept_->size(), 0);
    std::vector<TreeElement> picked;
    picked.reserve(held.size());
    for (uint32_t i : held) {
      is_held[i] = 1;
      picked.push_back({kept_->id(i), PaddedBox(kept_->Bounds(i))});
    }
    state_->AcceptBatch(picked);
    Box rest;
    for (size_t i = 0; i < kept_->size(); ++i)
      if (!is_held[i]) rest.Extend(PaddedBox(kept_->Bounds(i)));
    state_->AddRest(rest, kept_->size() - held.size());
  } else {
    // Nothing to move: the rules need only the share's hull.
    Box c;
    for (size_t i = 0; i < kept_->size(); ++i) c.Extend(PaddedBox(kept_->Bounds(i)));
    state_->SetSummary(c, kept_->size());
  }
  for (int side = 0; side < 2; ++side)
    if (sent_[side] > 0) state_->SetChildSummary(side, sent_box_[side], sent_[side]);
  TR_RETURN_IF_ERROR(Settle(held));
  kept_->ShrinkToFit();
  for (int side = 0; side < 2; ++side)
    if (out_[side].count() > 0 && !Send(side)) return ChildStopped(side);
  // The split and the moves keep the rules by construction; a broken one
  // is a bug here.
  if (std::string v = state_->Violation(); !v.empty())
    return absl::InternalError(absl::StrCat("placement broke the interval rules: ", v));
  // Until an edit the slot needs only its hull and count (SlotEdit fills
  // the state again), and the BVH's build, next, is the slot's peak.
  state_->KeepSummaryOnly();
  return absl::OkStatus();
}

bool SlotPlacement::Balances() const {
  return state_->HasChild(kLeftSide) && kept_->size() > limits_.capacity;
}

std::vector<uint32_t> SlotPlacement::MoveCandidates() const {
  // At most `excess` moves, each taking the least (hi, id) or the greatest
  // (lo, id) on the axis, and each rule check reading the least (lo, id)
  // and the greatest (hi, id) of what stays: the excess + 1 first of each
  // of those four orders hold every element the settling reads, so it
  // makes the moves it would make holding them all.
  const size_t n = kept_->size();
  const size_t k = std::min<size_t>(n, n - limits_.capacity + 1);
  struct Key {
    double v;
    ElementId id;
    uint32_t entry;
  };
  std::vector<Key> lo(n), hi(n);
  for (uint32_t i = 0; i < n; ++i) {
    const Box b = PaddedBox(kept_->Bounds(i));
    lo[i] = {b.lo[axis_], kept_->id(i), i};
    hi[i] = {b.hi[axis_], kept_->id(i), i};
  }
  auto less = [](const Key& a, const Key& b) { return a.v < b.v || (a.v == b.v && a.id < b.id); };
  auto greater = [](const Key& a, const Key& b) {
    return a.v > b.v || (a.v == b.v && a.id > b.id);
  };
  std::vector<char> pick(n, k < n ? 0 : 1);
  if (k < n) {
    for (std::vector<Key>* keys : {&lo, &hi}) {
      std::nth_element(keys->begin(), keys->begin() + (k - 1), keys->end(), less);
      for (size_t j = 0; j < k; ++j) pick[(*keys)[j].entry] = 1;
      std::nth_element(keys->begin(), keys->begin() + (k - 1), keys->end(), greater);
      for (size_t j = 0; j < k; ++j) pick[(*keys)[j].entry] = 1;
    }
  }
  std::vector<uint32_t> held;
  for (uint32_t i = 0; i < n; ++i)
    if (pick[i]) held.push_back(i);
  return held;
}

absl::Status SlotPlacement::Settle(const std::vector<uint32_t>& held) {
  if (!Balances()) return absl::OkStatus();
  absl::flat_hash_map<ElementId, uint32_t> entry;  // id -> the store's entry, of those held
  std::vector<char> moved;
  while (const std::optional<SlotState::Settled> m = state_->SettleOne(limits_.capacity)) {
    if (entry.empty()) {
      entry.reserve(held.size());
      for (uint32_t i : held) entry[kept_->id(i)] = i;
      moved.assign(kept_->size(), 0);
    }
    const uint32_t i = entry.at(m->element.id);
    moved[i] = 1;
    out_[m->side].Add(m->element.id, kept_->Get(i));
    ++sent_[m->side];
    if (out_[m->side].count() >= kElementsPerBatch && !Send(m->side)) return ChildStopped(m->side);
  }
  if (!moved.empty()) kept_->DropEntries(moved);
  return absl::OkStatus();
}

absl::Status SlotPlacement::ChildStopped(int side) {
  return absl::UnavailableError(
      absl::StrCat("the ", side == kLeftSide ? "left" : "right", " child stopped taking elements"));
}

absl::StatusOr<std::shared_ptr<const SlotGeometry>> SlotPlacement::Build(
    const std::shared_ptr<EmbreeDevice>& device, const ShadingContext& shading, double ray_reach) {
  std::shared_ptr<ElementStore> mine = std::move(kept_);
  auto proc = SlotGeometry::Create(device, std::move(mine), shading, ray_reach);
  if (!proc.ok()) return proc.status();
  return std::shared_ptr<const SlotGeometry>(*std::move(proc));
}
absl::StatusOr<std::shared_ptr<const SlotGeometry>> SlotPlacement::KeepWhole(
    std::shared_ptr<const ElementStore> elements, size_t materials,
    const std::shared_ptr<EmbreeDevice>& device, const ShadingContext& shading, double ray_reach,
    wire::SlotSummary& out) {
  Box c;
  for (size_t i = 0; i < elements->size(); ++i) {
    if (elements->material(i) >= materials)
      return absl::InvalidArgumentError(absl::StrCat("element ", elements->id(i), ": material ",
                                                     elements->material(i), " out of range (",
                                                     materials, ")"));
    c.Extend(PaddedBox(elements->Bounds(i)));  // the C box SlotState would hold
  }
  out.set_slot(kRootSlot);
  ToWire(c, *out.mutable_c_box());
  ToWire(c, *out.mutable_subtree_box());
  out.set_elements(elements->size());
  auto proc = SlotGeometry::Create(device, std::move(elements), shading, ray_reach);
  if (!proc.ok()) return proc.status();
  return std::shared_ptr<const SlotGeometry>(*std::move(proc));
}

void SlotPlacement::Summarize(wire::SlotSummary& own) const {
  own.set_slot(limits_.slot);
  ToWire(state_->size() > 0 ? state_->CBox() : Box(), *own.mutable_c_box());
  ToWire(state_->SubtreeBox(), *own.mutable_subtree_box());
  own.set_elements(state_->size());
}

}  // namespace treeray
