// What every node knows of the whole tree for routing rays: each slot's C
// box (the hull of the elements it holds itself), broadcast after
// balancing, and the subtree boxes that follow from them. A ray's route is
// the slots whose C box it meets, in order of (entry distance, slot): the
// packet need not carry it, since every node computes the same next stop
// from the ray and its current best hit.
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <vector>


#include "common/geometry.h"
#include "common/tree_slots.h"

namespace treeray {

struct RouteStop {
  Slot slot = 0;
  double t_entry = 0;
};

// A ray's stops still to come, the next one last. It is computed once,
// where the ray starts, and travels with it (1 byte a stop), so no later
// stop searches the tree again: each only checks that its next stop's box
// still meets the ray's interval, which its best hit may have shortened.
// Held inline up to kInline stops (no allocation per ray), beyond on the heap.
class Route {
 public:
  static constexpr size_t kInline = 14;
  Route() = default;
  Route(std::initializer_list<uint16_t> stops) {
    for (uint16_t k : stops) push_back(k);
  }
  bool empty() const { return size_ == 0; }
  size_t size() const { return size_; }
  void clear() {
    size_ = 0;
    spill_.clear();
  }
  void push_back(uint16_t k) {
    if (size_ < kInline && spill_.empty()) {
      inline_[size_++] = k;
      return;
    }
    if (spill_.empty()) spill_.assign(inline_.begin(), inline_.begin() + size_);
    spill_.push_back(k);
    ++size_;
  }
  uint16_t back() const { return spill_.empty() ? inline_[size_ - 1] : spill_.back(); }
  void pop_back() {
    --size_;
    if (!spill_.empty()) spill_.pop_back();
  }
  void assign(size_t n, uint16_t k) {
    clear();
    for (size_t i = 0; i < n; ++i) push_back(k);
  }
  uint16_t operator[](size_t i) const { return spill_.empty() ? inline_[i] : spill_[i]; }
  bool operator==(const Route& o) const {
    if (size_ != o.size_) return false;
    for (size_t i = 0; i < size_; ++i)
      if ((*this)[i] != o[i]) return false;
    return true;
  }

 private:
  uint32_t size_ = 0;
  std::array<uint16_t, kInline> inline_{};
  std::vector<uint16_t> spill_;  // all the stops, once more than kInline
};

class RoutingTable {
 public:
  RoutingTable() = default;
  // c_boxes[k] is slot k's C box (index 0 unused; empty when k holds none),
  // widened here by far more than double rounding, so that a ray is routed
  // to every slot that holds an element the exact test can accept.
  explicit RoutingTable(std::vector<Box> c_boxes);

  Slot slot_count() const { return static_cast<Slot>(c_boxes_.size() - 1); }
  const Box& c_box(Slot k) const { return c_boxes_[k]; }
  // The hull of the (widened) C boxes of slot k and all slots below it.
  const Box& subtree_box(Slot k) const { return subtree_boxes_[k]; }
  // Slot k's private area: a box inside its subtree box that meets no C
  // box outside the subtree (so no ancestor's, no other subtree's), with a
  // margin; empty when there is none. A segment inside it can meet only
  // slots of k's subtree, so its route is searched from k, not the root.
  const Box& private_box(Slot k) const { return private_boxes_[k]; }

  // The next slot after (after_t, after_slot) in (t_entry, slot) order whose
  // C box the segment [tmin, t_limit] of the ray meets; nullopt when none.
  // Use after_t = -infinity, after_slot = 0 for the first stop. Searches
  // the tree from the root and skips every subtree whose box the segment
  // misses or enters beyond the best stop found so far, so its cost follows
  // the slots near the ray, not the tree's size. `box_tests`, when given,
  // counts the boxes it tested.
  std::optional<RouteStop> Next(const Vec3& o, const Vec3& d, double tmin, double t_limit, double after_t,
                                Slot after_slot, uint64_t* box_tests = nullptr) const;
  // Every stop Next would give in turn for the segment [tmin, t_limit]
  // (in (t_entry, slot) order), into `route` with the first stop last.
  // Searches the tree from the deepest slot on the path from `start` (the
  // slot where the ray begins) to the root whose private area holds the
  // segment, else from the root, skipping subtrees the segment misses.
  // Returns the slot the search began at.
  Slot Plan(const Vec3& o, const Vec3& d, double tmin, double t_limit, Route& route, Slot start = kRootSlot,
            uint64_t* box_tests = nullptr) const;
  // Whether slot k's C box meets the segment: the one test a stop makes.
  bool Meets(Slot k, const Vec3& o, const Vec3& d, double tmin, double t_limit) const {
    return Entry(k, o, d, tmin, t_limit).has_value();
  }
  // The same by testing every slot's C box: the reference Next must equal.
  std::optional<RouteStop> NextByScan(const Vec3& o, const Vec3& d, double tmin, double t_limit, double after_t,
                                      Slot after_slot) const;
  // Where slot k's C box begins along the ray (clamped to tmin); nullopt
  // when the segment misses it.
  std::optional<double> Entry(Slot k, const Vec3& o, const Vec3& d, double tmin, double t_limit) const;

 private:
  // One ray's segment, set up once for the many box tests of a search.
  struct Query;
  static Query MakeQuery(const Vec3& o, const Vec3& d, double tmin, double t_limit);
  static std::optional<double> BoxEntry(const Box& b, const Query& q);
  // Whether the widened segment lies strictly inside box b.
  static bool SegmentInside(const Box& b, const Query& q);
  // The tree from slot `from`: each subtree whose box the segment meets and
  // `skip(entry)` does not refuse is entered, `visit(slot, entry)` called
  // for each C box met. Returns the boxes tested.
  template <typename Skip, typename Visit>
  uint64_t Descend(Slot from, const Query& q, Skip skip, Visit visit) const;
  void ComputePrivateBoxes();
  std::vector<Box> c_boxes_{Box()};
  std::vector<Box> subtree_boxes_{Box()};
  std::vector<Box> private_boxes_{Box()};
};

}  // namespace treeray
