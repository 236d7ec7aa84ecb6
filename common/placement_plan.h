// Placement that streams: each slot's boundaries are chosen before the
// elements arrive, from a sample of their boxes, so that a slot passes an
// element on to a child the moment it reads it and never holds more than
// its share. A slot with children keeps an element unless its padded box
// lies wholly below its left boundary (to the left subtree) or wholly above
// its right one (to the right); with left <= right the interval rules
// (common/interval_rules.h) hold on any elements that arrive, whatever the
// sample missed. The sample only decides how even the shares are.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "common/geometry.h"
#include "common/interval_rules.h"
#include "common/scene.h"
#include "common/tree_slots.h"

namespace treeray {

// One slot's boundaries on its dividing axis.
struct SlotSplit {
  double left_below = -kInfinity;  // hi < left_below: to the left subtree
  double right_above = kInfinity;  // lo > right_above: to the right subtree
};

// Where `e` (a padded extent on the slot's axis) goes: kLeftSide (0),
// kRightSide (1), or -1 when the slot keeps it.
inline int SplitSide(const SlotSplit& s, const Interval& e) {
  if (e.hi < s.left_below) return 0;
  if (e.lo > s.right_above) return 1;
  return -1;
}

// INVALID_ARGUMENT unless left_below <= right_above (neither NaN): the
// condition under which every split keeps the rules.
absl::Status CheckSplit(const SlotSplit& s);

// A deterministic sample of element boxes: the `max_size` elements whose
// ids hash lowest, whatever order they come in, so the coordinator (as it
// validates an upload) and the in-memory model (from a vector) pick the
// same ones.
class BoxSample {
 public:
  static constexpr size_t kDefaultSize = size_t{1} << 18;
  explicit BoxSample(size_t max_size = kDefaultSize) : max_size_(max_size) {}

  void Add(ElementId id, const Box& box);
  // Elements offered so far (the scene's count after the last).
  uint64_t offered() const { return offered_; }
  size_t size() const { return entries_.size(); }
  // Each box replaced by f(box) (an upload's world boxes made
  // camera-relative and padded once its camera is known).
  template <typename F>
  void MapBoxes(F f) {
    for (Entry& e : entries_) e.box = f(e.box);
  }
  std::vector<Box> Boxes() const;

 private:
  struct Entry {
    uint64_t hash;
    Box box;
  };
  size_t max_size_;
  uint64_t offered_ = 0;
  std::vector<Entry> entries_;  // a max-heap on hash once full
};

// Every slot's split for a tree of `slot_count` slots, and the share each
// slot is expected to keep. Chosen as the paper's balancing would leave an
// empty tree: a slot keeps `capacity` elements and passes the rest on in
// proportion to the slots below each side; where elements straddle too
// much for that, one boundary that fills both sides evenly.
class PlacementPlan {
 public:
  // `masses`: what each sampled box weighs in those shares (index = the
  // order of sample.Boxes()), as if it stood there that many times; empty
  // (or of another size): 1 each, the paper's element counts. Work-aware
  // balancing (coordinator/work_balance.h) weighs boxes by the CPU their
  // slot spent, so that slots share work rather than elements; a slot
  // then keeps `capacity` elements' worth of mass.
  static PlacementPlan FromSample(const BoxSample& sample, Slot slot_count, uint64_t capacity,
                                  const std::vector<uint32_t>& masses = {});

  Slot slot_count() const { return static_cast<Slot>(splits_.size() - 1); }
  const SlotSplit& split(Slot k) const { return splits_[k]; }
  // Elements slot k is expected to keep (exact when the sample holds every
  // element).
  uint64_t expected_share(Slot k) const { return shares_[k]; }
  // The slot that keeps an element whose padded box is `box`.
  Slot SlotOf(const Box& box) const;

 private:
  std::vector<SlotSplit> splits_;  // index = slot; [0] unused
  std::vector<uint64_t> shares_;
};

}  // namespace treeray
