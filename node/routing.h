// What every node knows of the whole tree for routing rays: each slot's C
// box (the hull of the elements it holds itself), broadcast after
// balancing, and the subtree boxes that follow from them. A ray's route is
// the slots whose C box it meets, in order of (entry distance, slot): the
// packet need not carry it, since every node computes the same next stop
// from the ray and its current best hit.
#pragma once

#include <optional>
#include <vector>

#include "common/geometry.h"
#include "common/tree_slots.h"

namespace treeray {

struct RouteStop {
  Slot slot = 0;
  double t_entry = 0;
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

  // The next slot after (after_t, after_slot) in (t_entry, slot) order whose
  // C box the segment [tmin, t_limit] of the ray meets; nullopt when none.
  // Use after_t = -infinity, after_slot = 0 for the first stop. Searches
  // the tree from the root and skips every subtree whose box the segment
  // misses or enters beyond the best stop found so far, so its cost follows
  // the slots near the ray, not the tree's size. `box_tests`, when given,
  // counts the boxes it tested.
  std::optional<RouteStop> Next(const Vec3& o, const Vec3& d, double tmin, double t_limit, double after_t,
                                Slot after_slot, uint64_t* box_tests = nullptr) const;
  // The same by testing every slot's C box: the reference Next must equal.
  std::optional<RouteStop> NextByScan(const Vec3& o, const Vec3& d, double tmin, double t_limit, double after_t,
                                      Slot after_slot) const;
  // Where slot k's C box begins along the ray (clamped to tmin); nullopt
  // when the segment misses it.
  std::optional<double> Entry(Slot k, const Vec3& o, const Vec3& d, double tmin, double t_limit) const;

 private:
  std::optional<double> BoxEntry(const Box& b, const Vec3& o, const Vec3& d, const Vec3& inv_d, double tmin,
                                 double t_limit) const;
  std::vector<Box> c_boxes_{Box()};
  std::vector<Box> subtree_boxes_{Box()};
};

}  // namespace treeray
