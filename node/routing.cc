#include "node/routing.h"

#include <limits>

namespace treeray {
namespace {

// A hit is accepted only where the exact (double) element test puts it,
// inside its element's box up to the double rounding of o + t d (a few
// 2^-53 of |o| + t). Boxes and segments are widened by 2^-40 of their
// magnitudes: far above that rounding, far below any modelling precision.
constexpr double kSlack = 0x1p-40;

}  // namespace

RoutingTable::RoutingTable(std::vector<Box> c_boxes) : c_boxes_(std::move(c_boxes)) {
  if (c_boxes_.empty()) c_boxes_.push_back(Box());
  for (Box& b : c_boxes_) {
    if (b.Empty()) continue;
    const double m = kSlack * std::max(MaxAbsComponent(b.lo), MaxAbsComponent(b.hi)) +
                     std::numeric_limits<double>::min();
    b.lo -= Vec3(m);
    b.hi += Vec3(m);
  }
}

std::optional<double> RoutingTable::Entry(Slot k, const Vec3& o, const Vec3& d, double tmin,
                                          double t_limit) const {
  const Box& b = c_boxes_[k];
  if (b.Empty()) return std::nullopt;
  const double slack = kSlack * (MaxAbsComponent(o) + (std::isinf(t_limit) ? tmin : t_limit));
  const SlabResult s = IntersectSlabs(b, o, d, tmin - slack, t_limit + slack);
  if (!s.hit) return std::nullopt;
  return std::max(s.t_enter, tmin);
}

std::optional<RouteStop> RoutingTable::Next(const Vec3& o, const Vec3& d, double tmin, double t_limit,
                                            double after_t, Slot after_slot) const {
  std::optional<RouteStop> best;
  for (Slot k = 1; k < c_boxes_.size(); ++k) {
    auto t = Entry(k, o, d, tmin, t_limit);
    if (!t) continue;
    const bool after = *t > after_t || (*t == after_t && k > after_slot);
    if (!after) continue;
    if (!best || *t < best->t_entry || (*t == best->t_entry && k < best->slot)) best = RouteStop{k, *t};
  }
  return best;
}

}  // namespace treeray
