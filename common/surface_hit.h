// Where a ray meets one element, decided in double: the exact element test
// (with the rule for the surface a ray leaves), the surface at the hit with
// a bound on its rounding error, and the origin a new ray leaves it from.
// The hit numerics of the renderer live here and nowhere else; every slot
// runs them, so a hit is the same wherever its element is stored.
#pragma once

#include <optional>

#include "common/geometry.h"
#include "common/scene.h"

namespace treeray {

// A ray segment as the element tests see it. `leaves` is the element whose
// surface the ray starts on (kNoElement when none); `inward` says the ray
// goes into it. A ray leaving a triangle cannot meet it again (a plane is
// crossed once); leaving a sphere or box outward it cannot either (they
// are convex); going inward it can meet only their far side.
struct RaySegment {
  Vec3 origin;
  Vec3 dir;
  double tmin = 0;
  double tmax = kInfinity;  // inclusive
  ElementId leaves = kNoElement;
  bool inward = false;
};

struct ElementHit {
  double t = kInfinity;
  double b1 = 0, b2 = 0;  // triangle: barycentric weights of v1, v2
  int axis = 0;           // box: the axis of the face hit
  bool exit = false;      // box: the ray leaves the box there
};

// The exact hit of `ray` on element `e` (scene id `id`) in (tmin, tmax].
std::optional<ElementHit> IntersectElement(const Element& e, ElementId id, const RaySegment& ray);
// The same for a sphere given by its centre and radius (no Element made).
std::optional<ElementHit> IntersectSphereElement(const Vec3& center, double radius, ElementId id,
                                                 const RaySegment& ray);

// The surface at a hit: position with a componentwise bound on its
// rounding error, geometric normal n_g (outward for spheres and boxes), the
// viewer-side shading normal n, and whether the ray enters the surface.
struct SurfacePoint {
  Vec3 p{0};
  Vec3 p_error{0};
  Vec3 ng{0};
  Vec3 n{0};
  bool entering = true;
};

// SCENE_FORMAT.md's normals at `hit`, the hit of direction `dir` from `origin`.
SurfacePoint MakeSurfacePoint(const Element& e, const Vec3& origin, const Vec3& dir,
                              const ElementHit& hit);

// The origin of a ray leaving `sp` in direction `dir`: moved along n_g to
// the side `dir` travels into by the error bound of the hit point (as
// pbrt-v4's OffsetRayOrigin does), then one rounding further, so that it
// lies strictly on that side of the true surface.
Vec3 OffsetOrigin(const SurfacePoint& sp, const Vec3& dir);
// The same for any ray that goes into the element (`inward`) or out of it:
// the origin depends on no more than that side.
Vec3 OffsetOriginOnSide(const SurfacePoint& sp, bool inward);

// Whether a ray leaving `sp` in direction `dir` goes into the element
// (the side OffsetOrigin puts its origin on).
inline bool GoesInward(const SurfacePoint& sp, const Vec3& dir) { return glm::dot(dir, sp.ng) < 0; }

}  // namespace treeray
