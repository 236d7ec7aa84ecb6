#include "node/tree_edit.h"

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

SlotEdit::SlotEdit(SlotState& state, std::shared_ptr<const ElementStore> own) : state_(state), own_(std::move(own)) {
  const size_t n = own_ ? own_->size() : 0;
  id_of_.resize(n);
  gone_.assign(n, 0);
  entry_.reserve(n);
  std::vector<TreeElement> fill;
  const bool unfilled = state_.size() == 0 && n > 0;
  for (uint32_t i = 0; i < n; ++i) {
    id_of_[i] = own_->id(i);
    entry_[own_->id(i)] = i;
    if (unfilled) fill.push_back({own_->id(i), PaddedBox(own_->Bounds(i))});
  }
  if (unfilled) state_.AcceptBatch(fill);
}

bool SlotEdit::Remove(ElementId id) {
  if (state_.BoxOf(id) == nullptr) return false;
  state_.Remove(id);
  if (auto it = entry_.find(id); it != entry_.end()) {
    gone_[it->second] = 1;
    entry_.erase(it);
  } else {
    added_.erase(id);
  }
  changed_ = true;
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
    if (!to) return absl::InternalError(absl::StrCat("renumber: element ", id, " is in no kept range"));
    all.push_back({*to, box});
  }
  std::vector<ElementId> ids;
  ids.reserve(all.size());
  for (const auto& [id, box] : state_.elements()) ids.push_back(id);
  for (ElementId id : ids) state_.Remove(id);
  state_.AcceptBatch(all);
  absl::flat_hash_map<ElementId, uint32_t> entry;
  entry.reserve(entry_.size());
  for (const auto& [id, i] : entry_) {
    const ElementId to = *Renumbered(id, ranges);  // every held id was in the state
    id_of_[i] = to;
    entry[to] = i;
  }
  entry_ = std::move(entry);
  absl::flat_hash_map<ElementId, Element> added;
  for (auto& [id, e] : added_) added[*Renumbered(id, ranges)] = e;
  added_ = std::move(added);
  changed_ = true;
  return absl::OkStatus();
}

void SlotEdit::Add(ElementId id, const Element& e) {
  state_.Accept({id, PaddedBox(e.Bounds())});
  added_[id] = e;
  changed_ = true;
}

absl::StatusOr<Element> SlotEdit::Take(ElementId id) {
  Element e;
  if (auto it = entry_.find(id); it != entry_.end()) {
    e = own_->Get(it->second);
    gone_[it->second] = 1;
    entry_.erase(it);
  } else if (auto a = added_.find(id); a != added_.end()) {
    e = a->second;
    added_.erase(a);
  } else {
    return absl::InternalError(absl::StrCat("element ", id, " is in the slot's state but not among its elements"));
  }
  state_.Remove(id);
  changed_ = true;
  return e;
}

std::shared_ptr<const ElementStore> SlotEdit::Store() const {
  auto store = std::make_shared<ElementStore>();
  VertexSharingBuilder b(*store);
  // In id order, as placement builds a slot's store.
  std::vector<std::pair<ElementId, const Element*>> added;
  added.reserve(added_.size());
  for (const auto& [id, e] : added_) added.emplace_back(id, &e);
  std::sort(added.begin(), added.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<std::pair<ElementId, uint32_t>> kept;
  kept.reserve(entry_.size());
  for (uint32_t i = 0; i < gone_.size(); ++i)
    if (!gone_[i]) kept.emplace_back(id_of_[i], i);
  std::sort(kept.begin(), kept.end());
  size_t a = 0;
  for (const auto& [id, i] : kept) {
    for (; a < added.size() && added[a].first < id; ++a) b.Add(added[a].first, *added[a].second);
    b.Add(id, own_->Get(i));
  }
  for (; a < added.size(); ++a) b.Add(added[a].first, *added[a].second);
  store->ShrinkToFit();
  return store;
}

}  // namespace treeray
