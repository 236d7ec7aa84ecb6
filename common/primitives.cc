#include "common/primitives.h"

#include <cmath>

namespace treeray {

std::optional<double> IntersectSphere(const Vec3& o, const Vec3& d,
                                      const Vec3& c, double r, double tmin,
                                      double tmax) {
  const double a = glm::dot(d, d);
  const Vec3 f = o - c;
  const double b = -glm::dot(f, d);  // = -b'/2 of the usual quadratic
  // Discriminant from the perpendicular distance, without cancellation.
  const Vec3 perp = f + (b / a) * d;
  const double disc = r * r - glm::dot(perp, perp);
  if (disc < 0) return std::nullopt;
  const double cq = glm::dot(f, f) - r * r;
  const double s = std::sqrt(a * disc);
  const double q = b + std::copysign(s, b);
  double t0, t1;
  if (q == 0) {
    t0 = t1 = 0;
  } else {
    t0 = cq / q;
    t1 = q / a;
  }
  if (t0 > t1) std::swap(t0, t1);
  if (t0 > tmin && t0 <= tmax) return t0;
  if (t1 > tmin && t1 <= tmax) return t1;
  return std::nullopt;
}

std::optional<BoxHit> IntersectBox(const Vec3& o, const Vec3& d,
                                   const Vec3& lo, const Vec3& hi, double tmin,
                                   double tmax) {
  double t_enter = -kInfinity, t_exit = kInfinity;
  int enter_axis = -1, exit_axis = -1;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (o[a] < lo[a] || o[a] > hi[a]) return std::nullopt;
      continue;
    }
    double ta = (lo[a] - o[a]) / d[a];
    double tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    if (ta > t_enter) {  // strict: the lowest axis keeps a tie
      t_enter = ta;
      enter_axis = a;
    }
    if (tb < t_exit) {
      t_exit = tb;
      exit_axis = a;
    }
  }
  if (t_enter > t_exit) return std::nullopt;
  if (t_enter > tmin && t_enter <= tmax) return BoxHit{t_enter, enter_axis};
  if (t_exit > tmin && t_exit <= tmax) return BoxHit{t_exit, exit_axis};
  return std::nullopt;
}

}  // namespace treeray
