#include "common/surface_hit.h"

#include <cmath>
#include <limits>

#include "common/primitives.h"

namespace treeray {
namespace {

// pbrt-v4's gamma(n): a bound on the relative error of n double roundings.
constexpr double Gamma(int n) {
  constexpr double u = 0x1p-53;
  return n * u / (1 - n * u);
}

}  // namespace

std::optional<ElementHit> IntersectElement(const Element& e, ElementId id, const RaySegment& r) {
  const bool own = id == r.leaves;
  switch (e.kind) {
    case ElementKind::kTriangle: {
      if (own) return std::nullopt;
      auto h = IntersectTriangle(r.origin, r.dir, e.v[0], e.v[1], e.v[2], r.tmin, r.tmax);
      if (!h) return std::nullopt;
      return ElementHit{h->t, h->b1, h->b2, 0, false};
    }
    case ElementKind::kSphere:
      return IntersectSphereElement(e.v[0], e.radius, id, r);
    case ElementKind::kBox: {
      if (own && !r.inward) return std::nullopt;
      auto h = IntersectBox(r.origin, r.dir, e.v[0], e.v[1], r.tmin, r.tmax, /*exit_only=*/own);
      if (!h) return std::nullopt;
      return ElementHit{h->t, 0, 0, h->axis, h->exit};
    }
  }
  return std::nullopt;
}

std::optional<ElementHit> IntersectSphereElement(const Vec3& center, double radius, ElementId id,
                                                 const RaySegment& r) {
  const bool own = id == r.leaves;
  if (own && !r.inward) return std::nullopt;
  auto t = IntersectSphere(r.origin, r.dir, center, radius, r.tmin, r.tmax, /*far_only=*/own);
  if (!t) return std::nullopt;
  return ElementHit{*t, 0, 0, 0, false};
}

SurfacePoint MakeSurfacePoint(const Element& e, const Vec3& origin, const Vec3& dir,
                              const ElementHit& hit) {
  SurfacePoint sp;
  switch (e.kind) {
    case ElementKind::kTriangle: {
      const double b1 = hit.b1, b2 = hit.b2, b0 = 1 - b1 - b2;
      sp.p = b0 * e.v[0] + b1 * e.v[1] + b2 * e.v[2];
      sp.p_error =
          Gamma(7) * (glm::abs(b0 * e.v[0]) + glm::abs(b1 * e.v[1]) + glm::abs(b2 * e.v[2]));
      sp.ng = glm::normalize(glm::cross(e.v[1] - e.v[0], e.v[2] - e.v[0]));
      if (e.flip_normal) sp.ng = -sp.ng;
      break;
    }
    case ElementKind::kSphere: {
      // Re-projected onto the sphere: the error is that of the projection,
      // not of o + t d (pbrt-v4's Sphere::Intersect does the same).
      const Vec3& c = e.v[0];
      const Vec3 q = origin + hit.t * dir - c;
      const double len = glm::length(q);
      const Vec3 local = len > 0 ? q * (e.radius / len) : Vec3(0, 0, e.radius);
      sp.p = c + local;
      sp.p_error = Gamma(7) * (glm::abs(c) + glm::abs(local));
      sp.ng = len > 0 ? q / len : Vec3(0, 0, 1);
      break;
    }
    case ElementKind::kBox: {
      const int a = hit.axis;
      // Entering through the face a ray crosses first in +a means the lo
      // face; leaving that way, the hi face.
      const bool hi_face = hit.exit == (dir[a] > 0);
      sp.p = origin + hit.t * dir;
      sp.p_error = Gamma(3) * (glm::abs(origin) + glm::abs(hit.t * dir));
      sp.p[a] = hi_face ? e.v[1][a] : e.v[0][a];  // on the face exactly
      sp.p_error[a] = Gamma(1) * std::abs(sp.p[a]);
      sp.ng = Vec3(0);
      sp.ng[a] = hi_face ? 1.0 : -1.0;
      break;
    }
  }
  sp.entering = glm::dot(dir, sp.ng) < 0;
  const Vec3 nf = sp.entering ? sp.ng : -sp.ng;
  sp.n = nf;
  if (e.kind == ElementKind::kTriangle && e.smooth) {
    const double b1 = hit.b1, b2 = hit.b2;
    Vec3 ns = (1 - b1 - b2) * e.n[0] + b1 * e.n[1] + b2 * e.n[2];
    const double len = glm::length(ns);
    if (len > 0 && std::isfinite(len)) {
      ns /= len;
      if (glm::dot(ns, nf) < 0) ns = -ns;
      if (glm::dot(ns, -dir) > 0) sp.n = ns;
    }
  }
  return sp;
}

Vec3 OffsetOrigin(const SurfacePoint& sp, const Vec3& dir) {
  return OffsetOriginOnSide(sp, GoesInward(sp, dir));
}

Vec3 OffsetOriginOnSide(const SurfacePoint& sp, bool inward) {
  // At least the smallest normal double: where the bound is zero (a point
  // exactly on an axis-aligned plane) the rounding step below still moves
  // the origin off the surface.
  const double d =
      std::max(glm::dot(glm::abs(sp.ng), sp.p_error), std::numeric_limits<double>::min());
  Vec3 offset = d * sp.ng;
  if (inward) offset = -offset;
  Vec3 po = sp.p + offset;
  // One rounding further, away from p, so that rounding the sum cannot
  // leave it on the surface.
  for (int i = 0; i < 3; ++i) {
    if (offset[i] > 0) po[i] = std::nextafter(po[i], kInfinity);
    if (offset[i] < 0) po[i] = std::nextafter(po[i], -kInfinity);
  }
  return po;
}

}  // namespace treeray
