#include "node/placement.h"

#include <algorithm>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "cluster/record_codec.h"
#include "cluster/scene_wire.h"
#include "common/interval_rules.h"

namespace treeray {
namespace {

// The id of a record DecodeElements has checked: its flags byte, then
// the id.
ElementId RecordId(absl::string_view record) {
  RecordReader in(record.data(), record.size());
  uint8_t flags = 0;
  uint32_t id = 0;
  in.U8(flags);
  in.Varint32(id);
  return id;
}

}  // namespace

SlotPlacement::SlotPlacement(Limits limits)
    : limits_(limits),
      may_pass_on_(static_cast<uint64_t>(LeftSlot(limits.slot)) <= limits.slot_count),
      state_(std::make_unique<SlotState>(limits.slot, limits.slot_count)) {}

absl::Status SlotPlacement::Add(wire::ElementBatch&& batch) {
  if (seen_.empty()) seen_.resize(limits_.element_count);
  const uint64_t index = batches_.size();
  const char* base = batch.records().data();
  absl::Status st = DecodeElements(
      batch, limits_.element_count, limits_.materials,
      [&](ElementId id, const Element& e, absl::string_view record) {
        if (seen_[id])
          return absl::InvalidArgumentError(absl::StrCat("element ", id, " given twice"));
        seen_[id] = true;
        boxes_.push_back({id, PaddedBox(e.Bounds())});
        if (may_pass_on_)
          records_.push_back(index << 32 | static_cast<uint64_t>(record.data() - base));
        else
          builder_->Add(id, e);
        return absl::OkStatus();
      });
  if (st.ok() && may_pass_on_) batches_.push_back(std::move(*batch.mutable_records()));
  if (st.ok())
    st = CheckFits(boxes_.size(), may_pass_on_ ? kPassingBytesPerElement : kKeptBytesPerElement,
                   "received");
  return st;
}

absl::Status SlotPlacement::CheckFits(uint64_t count, uint64_t per_element,
                                      const char* what) const {
  const uint64_t memory = limits_.memory_bytes;
  if (memory == 0 || count <= memory / per_element) return absl::OkStatus();
  const uint64_t need = count * per_element;
  return absl::ResourceExhaustedError(absl::StrCat(
      "does not fit: ", count, " elements ", what, " need about ", need, " bytes (", per_element,
      " per element); the node has ", memory, " (--memory): ", need - memory, " bytes short"));
}

absl::string_view SlotPlacement::Record(uint32_t entry) const {
  const std::string& b = batches_[records_[entry] >> 32];
  const size_t at = records_[entry] & 0xFFFFFFFFu;
  // A record ends where the next of its batch begins, or with the batch.
  const bool next_same =
      entry + 1 < records_.size() && (records_[entry + 1] >> 32) == (records_[entry] >> 32);
  const size_t end = next_same ? (records_[entry + 1] & 0xFFFFFFFFu) : b.size();
  return absl::string_view(b.data() + at, end - at);
}

absl::Status SlotPlacement::Balance() {
  builder_.reset();  // the vertex map is needed only while elements arrive
  std::vector<bool>().swap(seen_);
  given_->ShrinkToFit();
  // boxes_[i] is entry i: the split's indexes name entries.
  BatchSplit split =
      BalanceBatchStep(*state_, std::move(boxes_), limits_.capacity, limits_.slot_count,
                       /*indexes_only=*/true);
  std::vector<TreeElement>().swap(boxes_);
  for (int side = 0; side < 2; ++side) to_child_[side] = std::move(split.to_child_index[side]);
  return CheckFits(state_->size(), kKeptBytesPerElement, "kept");
}

absl::StatusOr<std::shared_ptr<const SlotGeometry>> SlotPlacement::Build(
    const std::shared_ptr<EmbreeDevice>& device, const ShadingContext& shading, double ray_reach) {
  std::shared_ptr<ElementStore> mine;
  if (!may_pass_on_) {
    // A slot with no children keeps all it was given: the store is its own.
    mine = std::move(given_);
  } else {
    // The children's shares are still streamed from the records: decode
    // this slot's (the entries no child takes) in id order into a store,
    // sharing vertices as they came.
    std::vector<char> moved(records_.size(), 0);
    for (const std::vector<uint32_t>& side : to_child_)
      for (uint32_t entry : side) moved[entry] = 1;
    std::vector<std::pair<ElementId, uint32_t>> own;  // (id, entry)
    own.reserve(state_->size());
    for (uint32_t i = 0; i < moved.size(); ++i)
      if (!moved[i]) own.emplace_back(RecordId(Record(i)), i);
    std::sort(own.begin(), own.end());
    mine = std::make_shared<ElementStore>();
    VertexSharingBuilder b(*mine);
    ElementBatchWriter batch;
    auto flush = [&]() -> absl::Status {
      wire::ElementBatch msg = batch.Take();
      return DecodeElements(msg, limits_.element_count, limits_.materials,
                            [&b](ElementId id, const Element& e, absl::string_view) {
                              b.Add(id, e);
                              return absl::OkStatus();
                            });
    };
    for (const auto& [id, entry] : own) {
      batch.AddRecord(Record(entry));
      if (batch.count() >= kElementsPerBatch)
        if (absl::Status st = flush(); !st.ok()) return st;
    }
    if (absl::Status st = flush(); !st.ok()) return st;
    mine->ShrinkToFit();
  }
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
