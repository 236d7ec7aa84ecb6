#include "node/routing.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace treeray {
namespace {

// A hit is accepted only where the exact (double) element test puts it,
// inside its element's box up to the double rounding of o + t d (a few
// 2^-53 of |o| + t). Boxes and segments are widened by 2^-40 of their
// magnitudes: far above that rounding, far below any modelling precision.
constexpr double kSlack = 0x1p-40;

// Up to this many non-empty C boxes a route is planned by one pass over
// all of them: a pass has no stack and no branch per box to mispredict,
// and costs less than the descent's pruning saves (treeray_bench routing,
// tests/bench/README.md, "Routes planned by one pass, ...").
constexpr size_t kScanUpTo = 64;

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
  for (Slot k = 1; k < c_boxes_.size(); ++k) {
    const Box& b = c_boxes_[k];
    if (b.Empty()) continue;
    for (int a = 0; a < 3; ++a) {
      flat_[a].push_back(b.lo[a]);
      flat_[3 + a].push_back(b.hi[a]);
    }
    flat_slots_.push_back(k);
  }
  // Children have larger slot numbers: fold them in from the bottom up.
  subtree_boxes_ = c_boxes_;
  for (Slot k = slot_count(); k > kRootSlot; --k)
    subtree_boxes_[ParentSlot(k)].Extend(subtree_boxes_[k]);
  ComputePrivateBoxes();
}

namespace {

bool Overlap(const Box& a, const Box& b) {
  if (a.Empty() || b.Empty()) return false;
  for (int ax = 0; ax < 3; ++ax)
    if (a.hi[ax] < b.lo[ax] || b.hi[ax] < a.lo[ax]) return false;
  return true;
}

// How much of `of` the box keeps, as a product of per-axis fractions (an
// axis with no extent counts as kept), so flat boxes compare too.
double Share(const Box& b, const Box& of) {
  double s = 1;
  for (int ax = 0; ax < 3; ++ax) {
    const double w = of.hi[ax] - of.lo[ax];
    if (w > 0) s *= (b.hi[ax] - b.lo[ax]) / w;
  }
  return s;
}

}  // namespace

// The boxes outside slot k's subtree are, along its path to the root, each
// ancestor's C box and the subtree box of the ancestor's other child. From
// k's subtree box each of those it overlaps is cut off by the one face cut
// that keeps the most (a greedy choice: the area need not be the largest,
// only free of them). Cutting only shrinks the box, so it stays free of
// every box cut before. The margin keeps a segment inside the area away
// from every outside box by far more than the slab test's rounding.
void RoutingTable::ComputePrivateBoxes() {
  const Slot n = slot_count();
  private_boxes_.assign(n + 1, Box());
  if (n >= kRootSlot) private_boxes_[kRootSlot] = subtree_boxes_[kRootSlot];
  for (Slot k = kRootSlot + 1; k <= n; ++k) {
    Box p = subtree_boxes_[k];
    const Box whole = p;
    for (Slot child = k; child != kRootSlot && !p.Empty(); child = ParentSlot(child)) {
      const Slot a = ParentSlot(child);
      const Slot other = child == LeftSlot(a) ? RightSlot(a) : LeftSlot(a);
      for (const Box* b : {&c_boxes_[a], other <= n ? &subtree_boxes_[other] : nullptr}) {
        if (b == nullptr || !Overlap(p, *b)) continue;
        Box best;  // empty: no cut leaves anything
        double best_share = -1;
        for (int ax = 0; ax < 3; ++ax) {
          if (b->lo[ax] > p.lo[ax]) {  // keep what lies below b
            Box c = p;
            c.hi[ax] = b->lo[ax];
            if (const double s = Share(c, whole); s > best_share) best = c, best_share = s;
          }
          if (b->hi[ax] < p.hi[ax]) {  // keep what lies above b
            Box c = p;
            c.lo[ax] = b->hi[ax];
            if (const double s = Share(c, whole); s > best_share) best = c, best_share = s;
          }
        }
        p = best;
        if (p.Empty()) break;
      }
    }
    if (p.Empty()) continue;
    const double m = kSlack * std::max(MaxAbsComponent(p.lo), MaxAbsComponent(p.hi)) +
                     std::numeric_limits<double>::min();
    p.lo += Vec3(m);
    p.hi -= Vec3(m);
    if (p.lo.x < p.hi.x && p.lo.y < p.hi.y && p.lo.z < p.hi.z) private_boxes_[k] = p;
  }
}

struct RoutingTable::Query {
  Vec3 o, d, inv;
  double tmin = 0;
  double lo = 0, hi = 0;  // the segment widened by the slack
  bool exact = false;     // a direction component is subnormal: take IntersectSlabs' path
};

RoutingTable::Query RoutingTable::MakeQuery(const Vec3& o, const Vec3& d, double tmin,
                                            double t_limit) {
  Query q;
  q.o = o;
  q.d = d;
  q.inv = Inverse(d);
  q.tmin = tmin;
  const double slack = kSlack * (MaxAbsComponent(o) + (std::isinf(t_limit) ? tmin : t_limit));
  q.lo = tmin - slack;
  q.hi = t_limit + slack;
  for (int a = 0; a < 3; ++a)
    if (d[a] != 0 && std::abs(d[a]) < std::numeric_limits<double>::min()) q.exact = true;
  return q;
}

// The slab test clipped to the widened segment at once: the box is met
// when max(lo, entries) <= min(hi, exits), which is IntersectSlabs' hit
// for the same segment; the entry is then clamped to tmin.
std::optional<double> RoutingTable::BoxEntry(const Box& b, const Query& q) {
  if (b.Empty()) return std::nullopt;
  if (q.exact) {
    const SlabResult s = IntersectSlabs(b, q.o, q.d, q.inv, q.lo, q.hi);
    if (!s.hit) return std::nullopt;
    return std::max(s.t_enter, q.tmin);
  }
  double t0 = q.lo, t1 = q.hi;
  for (int a = 0; a < 3; ++a) {
    if (q.d[a] == 0) {  // parallel to this slab: inside it for all t, or never
      if (q.o[a] < b.lo[a] || q.o[a] > b.hi[a]) return std::nullopt;
      continue;
    }
    const double ta = (b.lo[a] - q.o[a]) * q.inv[a];
    const double tb = (b.hi[a] - q.o[a]) * q.inv[a];
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
  }
  if (!(t0 <= t1)) return std::nullopt;
  return std::max(t0, q.tmin);
}

void RoutingTable::ScanInto(const Query& q, std::vector<std::pair<double, Slot>>& met) const {
  // Two passes: the entries of all boxes, with no branch, so that the
  // compiler can test several boxes at once; then the boxes met.
  constexpr size_t kMax = kScanUpTo;
  double entry[kMax], exit[kMax];
  const size_t m = flat_slots_.size();
  const double *lx = flat_[0].data(), *ly = flat_[1].data(), *lz = flat_[2].data();
  const double *hx = flat_[3].data(), *hy = flat_[4].data(), *hz = flat_[5].data();
  const double ox = q.o.x, oy = q.o.y, oz = q.o.z;
  const double ix = q.inv.x, iy = q.inv.y, iz = q.inv.z;
  for (size_t i = 0; i < m; ++i) {
    // BoxEntry's arithmetic, operation for operation, so that the entries
    // and therefore the route's order are the same bits.
    const double ax = (lx[i] - ox) * ix, bx = (hx[i] - ox) * ix;
    const double ay = (ly[i] - oy) * iy, by = (hy[i] - oy) * iy;
    const double az = (lz[i] - oz) * iz, bz = (hz[i] - oz) * iz;
    double t0 = std::max(q.lo, std::min(ax, bx));
    double t1 = std::min(q.hi, std::max(ax, bx));
    t0 = std::max(t0, std::min(ay, by));
    t1 = std::min(t1, std::max(ay, by));
    t0 = std::max(t0, std::min(az, bz));
    t1 = std::min(t1, std::max(az, bz));
    entry[i] = t0;
    exit[i] = t1;
  }
  for (size_t i = 0; i < m; ++i)
    if (entry[i] <= exit[i]) met.emplace_back(std::max(entry[i], q.tmin), flat_slots_[i]);
}

std::optional<double> RoutingTable::Entry(Slot k, const Vec3& o, const Vec3& d, double tmin,
                                          double t_limit) const {
  return BoxEntry(c_boxes_[k], MakeQuery(o, d, tmin, t_limit));
}

std::optional<RouteStop> RoutingTable::NextByScan(const Vec3& o, const Vec3& d, double tmin,
                                                  double t_limit, double after_t,
                                                  Slot after_slot) const {
  std::optional<RouteStop> best;
  const Query q = MakeQuery(o, d, tmin, t_limit);
  for (Slot k = 1; k < c_boxes_.size(); ++k) {
    auto t = BoxEntry(c_boxes_[k], q);
    if (!t) continue;
    const bool after = *t > after_t || (*t == after_t && k > after_slot);
    if (!after) continue;
    if (!best || *t < best->t_entry || (*t == best->t_entry && k < best->slot))
      best = RouteStop{k, *t};
  }
  return best;
}

bool RoutingTable::SegmentInside(const Box& b, const Query& q) {
  if (b.Empty() || !std::isfinite(q.lo) || !std::isfinite(q.hi)) return false;
  for (const double t : {q.lo, q.hi}) {
    const Vec3 p = q.o + t * q.d;
    for (int a = 0; a < 3; ++a)
      if (!(b.lo[a] < p[a] && p[a] < b.hi[a])) return false;
  }
  return true;  // the box is convex: the whole segment is inside
}

template <typename Skip, typename Visit>
uint64_t RoutingTable::Descend(Slot from, const Query& q, Skip skip, Visit visit) const {
  const Slot n = slot_count();
  Slot stack[64];
  int top = 0;
  if (n >= from && from >= kRootSlot) stack[top++] = from;
  uint64_t tests = 0;
  while (top > 0) {
    const Slot k = stack[--top];
    ++tests;
    const auto sub = BoxEntry(subtree_boxes_[k], q);
    if (!sub || skip(*sub)) continue;
    if (LeftSlot(k) > n) {  // a leaf: its subtree box is its C box
      visit(k, *sub);
      continue;
    }
    ++tests;
    if (auto t = BoxEntry(c_boxes_[k], q)) visit(k, *t);
    // Nearer child first (the left subtree lies lower on k's dividing
    // axis), so that a far one is more often skipped.
    const bool left_first = q.d[DividingAxis(k)] >= 0;
    for (Slot c :
         {left_first ? RightSlot(k) : LeftSlot(k), left_first ? LeftSlot(k) : RightSlot(k)})
      if (c <= n) stack[top++] = c;  // depth <= 31: at most 32 pending
  }
  return tests;
}

std::optional<RouteStop> RoutingTable::Next(const Vec3& o, const Vec3& d, double tmin,
                                            double t_limit, double after_t, Slot after_slot,
                                            uint64_t* box_tests) const {
  // A subtree box holds every C box below it, and the slab test is
  // monotone in the box, so a subtree entered beyond the best stop so far
  // (or missed) holds no better stop. The segment's end is the same for
  // both tests, so what they prune and find is exactly what the scan finds.
  std::optional<RouteStop> best;
  const uint64_t tests = Descend(
      kRootSlot, MakeQuery(o, d, tmin, t_limit),
      [&best](double sub) { return best && sub > best->t_entry; },
      [&](Slot k, double t) {
        const bool after = t > after_t || (t == after_t && k > after_slot);
        if (after && (!best || t < best->t_entry || (t == best->t_entry && k < best->slot)))
          best = RouteStop{k, t};
      });
  if (box_tests != nullptr) *box_tests += tests;
  return best;
}

Slot RoutingTable::Plan(const Vec3& o, const Vec3& d, double tmin, double t_limit, Route& route,
                        Slot start, uint64_t* box_tests) const {
  return PlanWith(/*may_scan=*/true, o, d, tmin, t_limit, route, start, box_tests);
}

Slot RoutingTable::PlanByDescent(const Vec3& o, const Vec3& d, double tmin, double t_limit,
                                 Route& route, Slot start, uint64_t* box_tests) const {
  return PlanWith(/*may_scan=*/false, o, d, tmin, t_limit, route, start, box_tests);
}

Slot RoutingTable::PlanWith(bool may_scan, const Vec3& o, const Vec3& d, double tmin,
                            double t_limit, Route& route, Slot start, uint64_t* box_tests) const {
  // Every C box the segment meets, collected by one pass over them all or
  // in one descent that skips only the subtrees it misses, then sorted by
  // (entry, slot) as Next orders them. A segment inside a private area meets nothing outside
  // that subtree, so the descent starts there and the slots above and
  // beside it are never tested (the paper's early stop of the upward search).
  thread_local std::vector<std::pair<double, Slot>> met;
  met.clear();
  const Query q = MakeQuery(o, d, tmin, t_limit);
  uint64_t tests = 0;
  Slot from = kRootSlot;
  if (std::isfinite(t_limit) && start > kRootSlot && start <= slot_count()) {
    for (Slot k = start; k > kRootSlot; k = ParentSlot(k)) {
      ++tests;
      if (SegmentInside(private_boxes_[k], q)) {
        from = k;
        break;
      }
    }
  }
  const bool scan = may_scan && from == kRootSlot && flat_slots_.size() <= kScanUpTo && !q.exact &&
                    q.d.x != 0 && q.d.y != 0 && q.d.z != 0;
  if (scan) {
    ScanInto(q, met);
    tests += flat_slots_.size();
  } else {
    tests += Descend(
        from, q, [](double) { return false; }, [](Slot k, double t) { met.emplace_back(t, k); });
  }
  // Mostly a handful of stops, for which an insertion sort beats
  // std::sort's set-up.
  if (met.size() <= 16) {
    for (size_t i = 1; i < met.size(); ++i)
      for (size_t j = i; j > 0 && met[j] < met[j - 1]; --j) std::swap(met[j], met[j - 1]);
  } else {
    std::sort(met.begin(), met.end());
  }
  route.clear();
  for (auto it = met.rbegin(); it != met.rend(); ++it)
    route.push_back(static_cast<uint16_t>(it->second));
  if (box_tests != nullptr) *box_tests += tests;
  return from;
}

}  // namespace treeray
