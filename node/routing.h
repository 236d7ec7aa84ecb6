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

#include "cluster/packets.h"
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
  std::optional<RouteStop> Next(const Vec3& o, const Vec3& d, double tmin, double t_limit,
                                double after_t, Slot after_slot,
                                uint64_t* box_tests = nullptr) const;
  // Every stop Next would give in turn for the segment [tmin, t_limit]
  // (in (t_entry, slot) order), into `route` with the first stop last.
  // Searches the tree from the deepest slot on the path from `start` (the
  // slot where the ray begins) to the root whose private area holds the
  // segment, else from the root, skipping subtrees the segment misses.
  // Returns the slot the search began at.
  Slot Plan(const Vec3& o, const Vec3& d, double tmin, double t_limit, Route& route,
            Slot start = kRootSlot, uint64_t* box_tests = nullptr) const;
  // The same route by the tree descent alone, which Plan uses above 64
  // non-empty slots (below, one pass over every C box is faster): for the
  // tests and the routing bench.
  Slot PlanByDescent(const Vec3& o, const Vec3& d, double tmin, double t_limit, Route& route,
                     Slot start = kRootSlot, uint64_t* box_tests = nullptr) const;
  // Whether slot k's C box meets the segment: the one test a stop makes.
  bool Meets(Slot k, const Vec3& o, const Vec3& d, double tmin, double t_limit) const {
    return Entry(k, o, d, tmin, t_limit).has_value();
  }
  // The same by testing every slot's C box: the reference Next must equal.
  std::optional<RouteStop> NextByScan(const Vec3& o, const Vec3& d, double tmin, double t_limit,
                                      double after_t, Slot after_slot) const;
  // Where slot k's C box begins along the ray (clamped to tmin); nullopt
  // when the segment misses it.
  std::optional<double> Entry(Slot k, const Vec3& o, const Vec3& d, double tmin,
                              double t_limit) const;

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
  // Every C box the segment meets, as (entry, slot), by one pass over the
  // non-empty ones; only for a query with no zero or subnormal direction
  // component, where it computes exactly what BoxEntry computes.
  void ScanInto(const Query& q, std::vector<std::pair<double, Slot>>& met) const;
  Slot PlanWith(bool may_scan, const Vec3& o, const Vec3& d, double tmin, double t_limit,
                Route& route, Slot start, uint64_t* box_tests) const;
  void ComputePrivateBoxes();
  std::vector<Box> c_boxes_{Box()};
  // The non-empty C boxes again, by axis and bound (lo x, y, z, hi x, y,
  // z), for the pass of ScanInto, and their slots.
  std::array<std::vector<double>, 6> flat_;
  std::vector<Slot> flat_slots_;
  std::vector<Box> subtree_boxes_{Box()};
  std::vector<Box> private_boxes_{Box()};
};

}  // namespace treeray
