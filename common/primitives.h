// Exact (double-precision) ray tests for the three element kinds: triangle,
// sphere and box. Every slot decides hits with these, so that the winner
// is the same wherever an element is stored; Embree's float copy of the
// scene only proposes candidates (common/intersector.h).
#pragma once

#include <optional>

#include "common/geometry.h"

namespace treeray {

// Smallest root t of |o + t d - c| = r with tmin < t <= tmax; with
// `far_only`, only the larger root (a ray that starts on the sphere and
// goes inside can meet only its far side). Uses the cancellation-free form
// (Ray Tracing Gems, ch. 7), so grazing rays and small spheres far from the
// origin keep their precision.
std::optional<double> IntersectSphere(const Vec3& o, const Vec3& d, const Vec3& c, double r,
                                      double tmin, double tmax, bool far_only = false);

struct BoxHit {
  double t;
  int axis;   // axis of the face hit
  bool exit;  // the ray leaves the box there (else it enters)
};
// Nearest t in (tmin, tmax] where the ray crosses the box surface (the entry
// when outside, the exit when inside); with `exit_only`, only the exit. The
// face is the axis whose slab gives t, the lowest axis on a tie.
std::optional<BoxHit> IntersectBox(const Vec3& o, const Vec3& d, const Vec3& lo, const Vec3& hi,
                                   double tmin, double tmax, bool exit_only = false);

struct TriangleHit {
  double t;
  double b1, b2;  // barycentric weights of v1 and v2 (v0's is 1 - b1 - b2)
};
// Two-sided watertight ray-triangle test (Woop, Benthin and Wald 2013, in
// double as in pbrt-v4's Triangle::Intersect): edge functions are computed
// from each vertex's sheared coordinates alone, so a ray through an edge
// that two triangles share hits at least one of them. tmin < t <= tmax.
std::optional<TriangleHit> IntersectTriangle(const Vec3& o, const Vec3& d, const Vec3& v0,
                                             const Vec3& v1, const Vec3& v2, double tmin,
                                             double tmax);

}  // namespace treeray
