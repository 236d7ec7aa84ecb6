// Basic geometric value types shared by every part: double-precision
// vectors, axis-aligned boxes and the slab test used for routing.
#pragma once

#include <algorithm>
#include <cmath>
#include <glm/glm.hpp>
#include <limits>
#include <string>

namespace treeray {

using Vec3 = glm::dvec3;

inline constexpr double kInfinity = std::numeric_limits<double>::infinity();

inline double MaxAbsComponent(const Vec3& v) {
  return std::max({std::abs(v.x), std::abs(v.y), std::abs(v.z)});
}

inline bool IsFinite(const Vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

std::string ToString(const Vec3& v);

// An axis-aligned box; default-constructed it is empty (lo > hi).
struct Box {
  Vec3 lo{kInfinity};
  Vec3 hi{-kInfinity};

  bool Empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
  void Extend(const Vec3& p) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  void Extend(const Box& b) {
    lo = glm::min(lo, b.lo);
    hi = glm::max(hi, b.hi);
  }
  Vec3 Center() const { return 0.5 * (lo + hi); }
  bool Contains(const Vec3& p) const {
    return p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && p.z >= lo.z && p.z <= hi.z;
  }
  std::string ToString() const;
};

// Where a ray meets a box: the parametric interval [t_enter, t_exit] clipped
// to [tmin, tmax]; `hit` is false when that interval is empty. Zero
// direction components are handled without producing NaN.
struct SlabResult {
  bool hit = false;
  double t_enter = 0;
  double t_exit = 0;
  int enter_axis = -1;  // axis whose slab gives t_enter (lowest on a tie)
  int exit_axis = -1;   // axis whose slab gives t_exit (lowest on a tie)
};
SlabResult IntersectSlabs(const Box& box, const Vec3& origin, const Vec3& dir, double tmin,
                          double tmax);
// The same with 1/dir computed once for many boxes (Inverse(dir)).
inline Vec3 Inverse(const Vec3& dir) { return Vec3(1.0) / dir; }
SlabResult IntersectSlabs(const Box& box, const Vec3& origin, const Vec3& dir, const Vec3& inv_dir,
                          double tmin, double tmax);

}  // namespace treeray
