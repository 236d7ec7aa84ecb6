#include "node/slot_edit.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/interval_rules.h"

namespace treeray {

std::optional<ElementId> Renumbered(ElementId id, const std::vector<IdRange>& ranges) {
  // Ranges come in ascending `first`: the last one starting at or below id.
  auto it = std::upper_bound(ranges.begin(), ranges.end(), id,
                             [](ElementId v, const IdRange& r) { return v < r.first; });
  if (it == ranges.begin()) return std::nullopt;
  --it;
  if (id - it->first >= it->count) return std::nullopt;
  return it->to + (id - it->first);
}

size_t SlotEdit::Fills(const SlotState& state, const SlotGeometry* own) {
  const size_t held = own ? own->size() : 0;
  return state.rest_count() > 0 || state.size() == 0 ? held : 0;
}

SlotEdit::SlotEdit(SlotState& state, std::shared_ptr<const SlotGeometry> own)
    : state_(state), own_(std::move(own)) {
  size_ = own_ ? own_->size() : 0;
  if (Fills(state_, own_.get()) > 0) {
    std::vector<TreeElement> fill;
    fill.reserve(size_);
    const ElementStore& st = own_->elements();
    for (uint32_t i = 0; i < size_; ++i) fill.push_back({st.id(i), PaddedBox(st.Bounds(i))});
    state_.Refill(fill);
  }
}

std::optional<uint32_t> SlotEdit::Entry(ElementId id) const {
  std::optional<uint32_t> e;
  if (renumbered_) {
    if (auto it = entry_.find(id); it != entry_.end()) e = it->second;
  } else if (own_) {
    if (auto found = own_->EntryOf(id)) e = static_cast<uint32_t>(*found);
  }
  if (e && !gone_.empty() && gone_[*e]) return std::nullopt;
  return e;
}

bool SlotEdit::Remove(ElementId id) {
  if (state_.BoxOf(id) == nullptr) return false;
  state_.Remove(id);
  if (auto e = Entry(id)) {
    if (gone_.empty()) gone_.assign(size_, 0);
    gone_[*e] = 1;
  } else {
    added_.erase(id);
  }
  ++changes_;
  return true;
}

absl::Status SlotEdit::Renumber(const std::vector<IdRange>& ranges) {
  if (ranges.empty()) return absl::OkStatus();
  // The ranges keep the ids' order, so the state's sort orders keep
  // their ties: only the ids change.
  std::vector<TreeElement> all;
  all.reserve(state_.size());
  for (const auto& [id, box] : state_.elements()) {
    const std::optional<ElementId> to = Renumbered(id, ranges);
    if (!to)
      return absl::InternalError(absl::StrCat("renumber: element ", id, " is in no kept range"));
    all.push_back({*to, box});
  }
  std::vector<ElementId> ids;
  ids.reserve(all.size());
  for (const auto& [id, box] : state_.elements()) ids.push_back(id);
  for (ElementId id : ids) state_.Remove(id);
  state_.AcceptBatch(all);
  // Every entry still held, by its new id.
  id_of_.assign(size_, kNoElement);
  entry_.clear();
  entry_.reserve(size_);
  if (gone_.empty()) gone_.assign(size_, 0);
  for (uint32_t i = 0; i < size_; ++i) {
    if (gone_[i]) continue;
    const ElementId old = renumbered_ ? id_of_[i] : own_->elements().id(i);
    const std::optional<ElementId> to = Renumbered(old, ranges);
    if (!to)
      return absl::InternalError(absl::StrCat("renumber: element ", old, " is in no kept range"));
    id_of_[i] = *to;
    entry_[*to] = i;
  }
  renumbered_ = true;
  absl::flat_hash_map<ElementId, Element> added;
  for (auto& [id, e] : added_) added[*Renumbered(id, ranges)] = e;
  added_ = std::move(added);
  ++changes_;
  return absl::OkStatus();
}

void SlotEdit::Add(ElementId id, const Element& e) {
  state_.Accept({id, PaddedBox(e.Bounds())});
  added_[id] = e;
  ++changes_;
}

absl::StatusOr<Element> SlotEdit::Take(ElementId id) {
  Element e;
  if (auto entry = Entry(id)) {
    e = own_->elements().Get(*entry);
    if (gone_.empty()) gone_.assign(size_, 0);
    gone_[*entry] = 1;
  } else if (auto a = added_.find(id); a != added_.end()) {
    e = a->second;
    added_.erase(a);
  } else {
    return absl::InternalError(
        absl::StrCat("element ", id, " is in the slot's state but not among its elements"));
  }
  state_.Remove(id);
  ++changes_;
  return e;
}

std::shared_ptr<const ElementStore> SlotEdit::Store() const {
  auto store = std::make_shared<ElementStore>(
      own_ ? own_->elements().Without(gone_, renumbered_ ? id_of_ : std::vector<ElementId>{})
           : ElementStore());
  VertexSharingBuilder b(*store);
  std::vector<std::pair<ElementId, const Element*>> added;
  added.reserve(added_.size());
  for (const auto& [id, e] : added_) added.emplace_back(id, &e);
  std::sort(added.begin(), added.end(),
            [](const auto& a, const auto& c) { return a.first < c.first; });
  for (const auto& [id, e] : added) b.Add(id, *e);
  return store;
}

}  // namespace treeray
