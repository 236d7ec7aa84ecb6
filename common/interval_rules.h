// The interval rules of the tree of processors, in one place: element
// extents padded to true intervals, and the paper's three assertions that
// must hold at every node in its dividing axis.
#pragma once

#include <string>

#include "common/geometry.h"

namespace treeray {

// A closed interval on one axis; empty when lo > hi.
struct Interval {
  double lo = kInfinity;
  double hi = -kInfinity;

  bool Empty() const { return lo > hi; }
  void Extend(const Interval& o) {
    lo = std::min(lo, o.lo);
    hi = std::max(hi, o.hi);
  }
  bool Contains(const Interval& o) const { return o.lo >= lo && o.hi <= hi; }
  std::string ToString() const;
};

inline Interval AxisInterval(const Box& b, int axis) { return {b.lo[axis], b.hi[axis]}; }

// How far a flat extent at coordinate x is widened on each side: a fixed
// fraction of the coordinate's magnitude, so it stays a true interval at
// 1e5 and at 1e-4 alike.
double PadAmount(double x);

// The element's box with every flat extent padded to a true interval.
Box PaddedBox(const Box& b);

// Which of the three assertions fails for centre c, left l and right r on
// a node's dividing axis; empty when all hold. Each assertion applies only
// where its sets are non-empty:
//   L.hi < R.lo   left and right do not overlap;
//   C.lo < R.lo   centre and right overlap only partly;
//   C.hi > L.hi   centre and left overlap only partly.
std::string RuleViolation(const Interval& c, const Interval& l, const Interval& r);
inline bool RulesHold(const Interval& c, const Interval& l, const Interval& r) {
  return RuleViolation(c, l, r).empty();
}

}  // namespace treeray
