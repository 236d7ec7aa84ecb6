// One slot's part in editing a placed scene (the paper's live tree): the
// elements it holds change while its interval state follows, by the same
// rules as placement (common/interval_tree.h). What is removed leaves the
// slot's C area; kept ids are renumbered when objects before them went;
// what is inserted or pulled up enters C; balancing picks what goes down
// to a child with SlotState::ChooseMove. No gRPC here: the node's service
// (node/node_host.h) sends the children their shares and asks them for
// the elements a repair pulls up.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "common/element_store.h"
#include "common/interval_tree.h"

namespace treeray {

// Kept ids [first, first + count) become [to, to + count).
struct IdRange {
  ElementId first = 0;
  uint32_t count = 0;
  ElementId to = 0;
};

class SlotEdit {
 public:
  // `state` is the slot's, changed in place; `own` the elements its
  // intersector holds now (null = none). A slot whose state was never
  // filled (a tree of one slot keeps its scene whole) gets it filled here.
  SlotEdit(SlotState& state, std::shared_ptr<const ElementStore> own);

  // Takes the element out when this slot holds it.
  bool Remove(ElementId id);
  // Every element held gets its id after the edit; fails naming an id no
  // range covers (the coordinator's renumbering and the slot disagree).
  absl::Status Renumber(const std::vector<IdRange>& ranges);
  // Into the C area (an insert, or an element a repair pulled up).
  void Add(ElementId id, const Element& e);
  // Out of the C area, for a child or a parent; the element as held.
  absl::StatusOr<Element> Take(ElementId id);

  bool changed() const { return changed_; }
  // The slot's elements now, vertices shared as they were.
  std::shared_ptr<const ElementStore> Store() const;

 private:
  SlotState& state_;
  std::shared_ptr<const ElementStore> own_;
  absl::flat_hash_map<ElementId, uint32_t> entry_;  // current id -> entry of own_
  std::vector<ElementId> id_of_;                    // per entry: its current id
  std::vector<char> gone_;                          // per entry: removed or taken
  absl::flat_hash_map<ElementId, Element> added_;   // current id -> element
  bool changed_ = false;
};

// The id `id` takes, or nullopt when no range covers it.
std::optional<ElementId> Renumbered(ElementId id, const std::vector<IdRange>& ranges);

}  // namespace treeray
