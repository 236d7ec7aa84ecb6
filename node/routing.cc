#include "node/routing.h"

namespace treeray {

RoutingTable::RoutingTable(std::vector<Box> c_boxes) : c_boxes_(std::move(c_boxes)) {
  if (c_boxes_.empty()) c_boxes_.push_back(Box());
}

std::optional<double> RoutingTable::Entry(Slot k, const Vec3& o, const Vec3& d, double tmin,
                                          double t_limit) const {
  const Box& b = c_boxes_[k];
  if (b.Empty()) return std::nullopt;
  const SlabResult s = IntersectSlabs(b, o, d, tmin, t_limit);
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
