// Whitted shading (SCENE_FORMAT.md "Shading"): at a ray's nearest hit,
// the local terms and the secondary rays that the scene calls for. This is
// the one place the shading model lives; every node runs it at its hits.
#pragma once

#include <vector>

#include "common/intersector.h"
#include "common/ray.h"
#include "common/scene.h"

namespace treeray {

// The surface at a hit: position, geometric normal n_g, the viewer-side
// shading normal n, and whether the ray enters the surface.
struct SurfacePoint {
  Vec3 p;
  Vec3 ng;
  Vec3 n;
  bool entering = true;
};

// Geometry of the hit of `ray` on element `e` at `hit`.
SurfacePoint MakeSurfacePoint(const Element& e, const Vec3& origin, const Vec3& dir,
                              const Hit& hit);

// The origin a ray leaving `sp` in direction `dir` starts from: offset along
// n_g to the side `dir` travels into, by an amount scaled to the hit's
// coordinates (floats for triangles, which Embree intersects in float).
Vec3 OffsetOrigin(const SurfacePoint& sp, const Vec3& dir, ElementKind kind,
                  const Vec3& incoming_origin);

// What a scene needs at every hit, shared by all nodes (lights and
// materials are broadcast).
struct ShadingContext {
  const std::vector<Material>* materials = nullptr;
  const std::vector<Light>* lights = nullptr;
  RenderSettings settings;
};

// Shades `ray`'s hit: returns the local radiance (emission + ambient, not
// yet weighted by ray.weight) and appends shadow, reflected and refracted
// rays to `spawned`. Only rays with a non-zero contribution are spawned.
Vec3 Shade(const ShadingContext& ctx, const RayWork& ray, const Element& e, const Hit& hit,
           std::vector<RayWork>& spawned);

}  // namespace treeray
