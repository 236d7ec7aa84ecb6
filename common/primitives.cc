#include "common/primitives.h"

#include <cmath>
#include <utility>

namespace treeray {

std::optional<double> IntersectSphere(const Vec3& o, const Vec3& d, const Vec3& c, double r,
                                      double tmin, double tmax, bool far_only) {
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
  if (!far_only && t0 > tmin && t0 <= tmax) return t0;
  if (t1 > tmin && t1 <= tmax) return t1;
  return std::nullopt;
}

std::optional<BoxHit> IntersectBox(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi,
                                   double tmin, double tmax, bool exit_only) {
  double t_enter = -kInfinity, t_exit = kInfinity;
  int enter_axis = -1, exit_axis = -1;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (o[a] < lo[a] || o[a] > hi[a]) return std::nullopt;
      continue;
    }
    // Divide rather than multiply by 1/d: 1/d of a subnormal component is
    // infinite, and infinity times a zero distance is NaN.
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
  if (!exit_only && t_enter > tmin && t_enter <= tmax) return BoxHit{t_enter, enter_axis, false};
  if (t_exit > tmin && t_exit <= tmax) return BoxHit{t_exit, exit_axis, true};
  return std::nullopt;
}

std::optional<TriangleHit> IntersectTriangle(const Vec3& o, const Vec3& d, const Vec3& v0,
                                             const Vec3& v1, const Vec3& v2, double tmin,
                                             double tmax) {
  // Translate to the ray origin and permute so that z is d's largest axis.
  const Vec3 ad = glm::abs(d);
  const int kz = ad.x > ad.y ? (ad.x > ad.z ? 0 : 2) : (ad.y > ad.z ? 1 : 2);
  const int kx = kz == 2 ? 0 : kz + 1;
  const int ky = kx == 2 ? 0 : kx + 1;
  const double dz = d[kz];
  if (dz == 0) return std::nullopt;  // zero direction
  const double sx = -d[kx] / dz, sy = -d[ky] / dz, sz = 1 / dz;
  Vec3 p[3];
  const Vec3* v[3] = {&v0, &v1, &v2};
  for (int i = 0; i < 3; ++i) {
    const Vec3 q = *v[i] - o;
    // Shear so that the ray is the +z axis; each vertex on its own.
    p[i] = Vec3(q[kx] + sx * q[kz], q[ky] + sy * q[kz], q[kz]);
  }
  // fl(a*b - c*d) = -fl(c*d - a*b): an edge shared by two triangles gets
  // exactly opposite values in both (no FMA contraction: see CMakeLists).
  const double e0 = p[1].x * p[2].y - p[1].y * p[2].x;
  const double e1 = p[2].x * p[0].y - p[2].y * p[0].x;
  const double e2 = p[0].x * p[1].y - p[0].y * p[1].x;
  if ((e0 < 0 || e1 < 0 || e2 < 0) && (e0 > 0 || e1 > 0 || e2 > 0)) return std::nullopt;
  const double det = e0 + e1 + e2;
  if (det == 0 || !std::isfinite(det)) return std::nullopt;
  const double t_scaled = (e0 * p[0].z + e1 * p[1].z + e2 * p[2].z) * sz;
  const double inv = 1 / det;
  const double t = t_scaled * inv;
  if (!(t > tmin && t <= tmax)) return std::nullopt;
  return TriangleHit{t, e1 * inv, e2 * inv};
}

}  // namespace treeray
