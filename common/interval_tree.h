// The tree of processors as a model (no networking): SlotState is what one
// node keeps and decides for its own slot — its elements ordered on its
// dividing axis, its children's subtree summaries, the balancing choice and
// the "where may this element be" test; IntervalTree wires N slots together
// in memory (for the embedded renderer, the tests and `treeray tree`) and
// runs balancing, live edits, repairs and the invariant check.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/container/btree_set.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "common/geometry.h"
#include "common/interval_rules.h"
#include "common/placement_plan.h"
#include "common/scene.h"
#include "common/tree_slots.h"

namespace treeray {

// An element as the tree sees it: its id and its padded bounding box.
struct TreeElement {
  ElementId id;
  Box box;
};

enum Side : int { kLeftSide = 0, kRightSide = 1 };

class SlotState {
 public:
  SlotState(Slot slot, Slot slot_count);

  Slot slot() const { return slot_; }
  int axis() const { return axis_; }
  bool HasChild(int side) const { return child_slots_[side] > 0; }

  // Own elements (the C area): held one by one, and beside them perhaps a
  // rest counted only by its hull and count (below). BoxOf, elements and
  // Extreme see only those held; edits hold them all (Refill).
  void Accept(const TreeElement& e);
  void AcceptBatch(const std::vector<TreeElement>& batch);
  bool Remove(ElementId id);
  const Box* BoxOf(ElementId id) const;
  size_t size() const { return boxes_.size() + rest_count_; }
  const absl::flat_hash_map<ElementId, Box>& elements() const { return boxes_; }

  // The rest: own elements known only by their hull of padded boxes and
  // their count, without the per-element map and orders (about 100 bytes
  // an element). C, CBox, size, MayHold and Violation count them. A placed
  // slot keeps all its elements so until an edit needs them; a balancing
  // one holds only those that moves may reach (node/placement.h).
  void AddRest(const Box& hull, uint64_t count);
  // Every element into the rest: what a placed slot keeps.
  void KeepSummaryOnly();
  // Only a rest: a share placed with no balancing to do.
  void SetSummary(const Box& c_box, uint64_t count);
  // Holds `elements` one by one, and no rest: they must be the ones the
  // state stood for.
  void Refill(const std::vector<TreeElement>& elements);
  uint64_t rest_count() const { return rest_count_; }
  bool summary_only() const { return rest_count_ > 0 && boxes_.empty(); }

  // C, L, R on the dividing axis. C is exact at all times; L and R are the
  // children's last reported subtree hulls.
  Interval C() const;
  Interval ChildInterval(int side) const { return AxisInterval(child_box_[side], axis_); }
  const Box& CBox() const;
  Box SubtreeBox() const;
  uint64_t SubtreeCount() const { return size() + child_count_[0] + child_count_[1]; }

  // What a child reports after it changed: its subtree's box and count.
  void SetChildSummary(int side, const Box& box, uint64_t count);
  const Box& ChildBox(int side) const { return child_box_[side]; }
  uint64_t ChildCount(int side) const { return child_count_[side]; }
  // Child subtree fill: elements held / (capacity x slots in it).
  double ChildFill(int side, uint64_t capacity) const;

  struct Move {
    ElementId id;
    int side;
  };
  // The paper's balancing step. When this node holds more than `capacity`:
  // the leftmost element (least hi) towards the left subtree or the
  // rightmost (greatest lo) towards the right, the less full side first,
  // and only a move after which every rule still holds. nullopt when
  // nothing is to move or nothing may.
  std::optional<Move> ChooseMove(uint64_t capacity) const;
  bool MoveKeepsRules(ElementId id, int side) const;
  // Settling what a streamed placement left above capacity: the move
  // ChooseMove allows, made here (the element leaves C and its side's
  // summary grows by it) and returned for the caller to hand on; nullopt
  // when none is allowed.
  struct Settled {
    int side;
    TreeElement element;
  };
  std::optional<Settled> SettleOne(uint64_t capacity);
  // After C shrank: the child whose subtree's extreme must come up into
  // C (IntervalTree::Repair), or nullopt when every rule holds. Only a
  // shrinking C breaks a rule (C.lo at or past R.lo, C.hi at or below
  // L.hi), and an empty C over a non-empty subtree is refilled too.
  std::optional<int> RepairSide() const;

  // Which parts may hold an element with padded box `b`, by the rules.
  struct Where {
    bool centre = false, left = false, right = false;
  };
  Where MayHold(const Box& b) const;

  // The first rule that fails at this node with its current intervals.
  std::string Violation() const { return RuleViolation(C(), ChildInterval(0), ChildInterval(1)); }

  // Own element with the least lo (or greatest hi) on `axis`; O(n).
  std::optional<TreeElement> Extreme(int axis, bool least_lo) const;

  std::string ToString() const;

 private:
  Interval CWithout(ElementId id, const Interval& e) const;

  Slot slot_;
  int axis_;
  uint64_t child_slots_[2];
  absl::flat_hash_map<ElementId, Box> boxes_;
  absl::btree_set<std::pair<double, ElementId>> by_lo_, by_hi_;
  mutable Box c_box_;
  mutable bool c_box_stale_ = false;
  Box rest_box_;
  uint64_t rest_count_ = 0;
  Box child_box_[2];
  uint64_t child_count_[2] = {0, 0};
};

struct TreeBalance {
  uint64_t elements = 0;
  uint64_t max_per_slot = 0;
  double mean_per_slot = 0;
  double max_over_mean = 0;
  uint64_t empty_slots = 0;
  uint64_t over_capacity = 0;       // elements held above capacity, summed
  std::vector<double> depth_share;  // share of elements at each depth
  std::vector<uint64_t> per_slot;   // index = slot - 1
};

class IntervalTree {
 public:
  IntervalTree(Slot slot_count, uint64_t capacity);

  // A capacity that spreads `elements` over `slots` slots: ceil(E / N).
  static uint64_t DefaultCapacity(uint64_t elements, Slot slots);

  Slot slot_count() const { return n_; }
  uint64_t capacity() const { return capacity_; }
  const SlotState& slot(Slot k) const { return slots_[k]; }

  // Every element enters the root's C area; then the root balances and its
  // children in turn. Into an empty tree this places as the cluster does
  // (common/placement_plan.h): boundaries from a sample of the boxes, then
  // every element straight to the slot they name.
  void InsertAll(std::vector<TreeElement> elements);
  absl::Status Insert(const TreeElement& e);
  absl::Status Remove(ElementId id, const Box& box);
  // Keeps the element where it is when the rules hold with its new box,
  // else removes and inserts it again. Returns the slots it moved between
  // (0 when it stayed) through `moved_from`/`moved_to` when given.
  absl::Status Move(ElementId id, const Box& old_box, const Box& new_box);

  // Walks the interval rules from the root; `visited` counts nodes seen.
  std::optional<Slot> Locate(ElementId id, const Box& box, int* visited = nullptr) const;

  // Every rule at every slot on true hulls, stored summaries equal to the
  // true hulls and counts, each element stored exactly once.
  absl::Status CheckInvariants() const;

  // Share of slot k's subtree box that overlaps no ancestor's C box.
  double PrivateShare(Slot k) const;
  // Must a segment p0->p1 inside k's subtree check an ancestor's elements?
  bool SegmentNeedsAncestors(Slot k, const Vec3& p0, const Vec3& p1) const;

  TreeBalance Balance() const;
  // Elements moved between slots since construction (balancing and edits).
  uint64_t transfers() const { return transfers_; }

 private:
  void BalanceFrom(Slot k);
  void PlaceBatch(Slot k, std::vector<TreeElement> batch, const PlacementPlan& plan);
  void Report(Slot k);  // k's summary into its parent
  void ReportUp(Slot k);
  void Repair(Slot k);
  // Takes the element with the least lo (or greatest hi) on `axis` out of
  // the subtree rooted at `k`.
  std::optional<TreeElement> TakeExtreme(Slot k, int axis, bool least_lo);

  Slot n_;
  uint64_t capacity_;
  std::vector<SlotState> slots_;  // index = slot; [0] unused
  uint64_t transfers_ = 0;
};

}  // namespace treeray
