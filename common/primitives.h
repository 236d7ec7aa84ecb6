// Exact (double-precision) ray tests for the analytic elements, sphere and
// box, used inside Embree's user-geometry callbacks and by the tests.
#pragma once

#include <optional>

#include "common/geometry.h"

namespace treeray {

// Smallest root t of |o + t d - c| = r with tmin < t <= tmax. Uses the
// cancellation-free form (Ray Tracing Gems, ch. 7), so grazing rays and
// small spheres far from the origin keep their precision.
std::optional<double> IntersectSphere(const Vec3& o, const Vec3& d,
                                      const Vec3& c, double r, double tmin,
                                      double tmax);

struct BoxHit {
  double t;
  int axis;  // axis of the face hit
};
// Nearest t in (tmin, tmax] where the ray crosses the box surface (the entry
// when outside, the exit when inside). The face is the axis whose slab gives
// t, the lowest axis on a tie.
std::optional<BoxHit> IntersectBox(const Vec3& o, const Vec3& d,
                                   const Vec3& lo, const Vec3& hi, double tmin,
                                   double tmax);

}  // namespace treeray
