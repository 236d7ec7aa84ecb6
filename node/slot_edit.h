// One slot's part in editing a placed scene (the paper's live tree): the
// elements it holds change while its interval state follows, by the same
// rules as placement (common/interval_tree.h). What is removed leaves the
// slot's C area; kept ids are renumbered when objects before them went;
// what is inserted or pulled up enters C; balancing picks what goes down
// to a child with SlotState::ChooseMove. No gRPC here: the node's service
// (node/slot_editor.h) sends the children their shares and asks them for
// the elements a repair pulls up.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "cluster/id_range.h"
#include "common/element_store.h"
#include "common/interval_tree.h"
#include "node/slot_geometry.h"

namespace treeray {

class SlotEdit {
 public:
  // `state` is the slot's, changed in place; `own` the slot's intersector
  // now (null = none): its elements and its id lookup. A slot whose state
  // was never filled (a tree of one slot keeps its scene whole) or holds
  // a rest by its hull (placement leaves it so) gets it filled here.
  SlotEdit(SlotState& state, std::shared_ptr<const SlotGeometry> own);
  // Whether SlotEdit(state, own) fills the state: how many elements it
  // then adds (0: none).
  static size_t Fills(const SlotState& state, const SlotGeometry* own);

  // Takes the element out when this slot holds it.
  bool Remove(ElementId id);
  // Every element held gets its id after the edit; fails naming an id no
  // range covers (the coordinator's renumbering and the slot disagree).
  absl::Status Renumber(const std::vector<IdRange>& ranges);
  // Into the C area (an insert, or an element a repair pulled up).
  void Add(ElementId id, const Element& e);
  // Out of the C area, for a child or a parent; the element as held.
  absl::StatusOr<Element> Take(ElementId id);

  bool changed() const { return changes_ > 0; }
  // Counts every change: a store made at one count is current while it holds.
  uint64_t changes() const { return changes_; }
  // The slot's elements now: the kept ones copied as stored (no element
  // is decoded again), the new ones added with their vertices shared.
  std::shared_ptr<const ElementStore> Store() const;
  // Per entry of the intersector's store: removed or taken (empty: none).
  const std::vector<char>& gone() const { return gone_; }

 private:
  // The entry of the intersector's store that holds current id `id`.
  std::optional<uint32_t> Entry(ElementId id) const;

  SlotState& state_;
  std::shared_ptr<const SlotGeometry> own_;
  size_t size_ = 0;         // entries in own_'s store
  std::vector<char> gone_;  // per entry: removed or taken
  bool renumbered_ = false;
  std::vector<ElementId> id_of_;                    // after a renumbering: per entry, its id
  absl::flat_hash_map<ElementId, uint32_t> entry_;  // after a renumbering: id -> entry
  absl::flat_hash_map<ElementId, Element> added_;   // current id -> element
  uint64_t changes_ = 0;
};

// The id `id` takes, or nullopt when no range covers it.
std::optional<ElementId> Renumbered(ElementId id, const std::vector<IdRange>& ranges);

}  // namespace treeray
