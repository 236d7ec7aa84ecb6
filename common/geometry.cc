#include "common/geometry.h"

#include "absl/strings/str_format.h"

namespace treeray {

std::string ToString(const Vec3& v) { return absl::StrFormat("[%.9g, %.9g, %.9g]", v.x, v.y, v.z); }

std::string Box::ToString() const {
  if (Empty()) return "Box{empty}";
  return absl::StrFormat("Box{%s..%s}", treeray::ToString(lo), treeray::ToString(hi));
}

SlabResult IntersectSlabs(const Box& box, const Vec3& origin, const Vec3& dir, double tmin,
                          double tmax) {
  return IntersectSlabs(box, origin, dir, Inverse(dir), tmin, tmax);
}

SlabResult IntersectSlabs(const Box& box, const Vec3& origin, const Vec3& dir, const Vec3& inv_dir,
                          double tmin, double tmax) {
  SlabResult r;
  double t0 = -kInfinity, t1 = kInfinity;
  for (int a = 0; a < 3; ++a) {
    if (dir[a] == 0.0) {
      // Parallel to this slab: inside it for all t, or never.
      if (origin[a] < box.lo[a] || origin[a] > box.hi[a]) return r;
      continue;
    }
    // 1/dir of a subnormal component is infinite, and infinity times a
    // zero distance is NaN where the true quotient is 0.
    double ta = (box.lo[a] - origin[a]) * inv_dir[a];
    double tb = (box.hi[a] - origin[a]) * inv_dir[a];
    if (std::isnan(ta)) ta = 0;
    if (std::isnan(tb)) tb = 0;
    if (ta > tb) std::swap(ta, tb);
    if (ta > t0) {
      t0 = ta;
      r.enter_axis = a;
    }
    if (tb < t1) {
      t1 = tb;
      r.exit_axis = a;
    }
  }
  r.t_enter = t0;
  r.t_exit = t1;
  r.hit = t0 <= t1 && t1 >= tmin && t0 <= tmax;
  return r;
}

}  // namespace treeray
