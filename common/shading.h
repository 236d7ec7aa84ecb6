// Whitted shading (SCENE_FORMAT.md "Shading"): at a ray's nearest hit,
// the local terms and the secondary rays that the scene calls for. This is
// the one place the shading model lives; every node runs it at its hits.
#pragma once

#include <vector>

#include "common/ray.h"
#include "common/scene.h"

namespace treeray {

// What a scene needs at every hit, shared by all nodes (lights and
// materials are broadcast).
struct ShadingContext {
  const std::vector<Material>* materials = nullptr;
  const std::vector<Light>* lights = nullptr;
  RenderSettings settings;
};

// Shades `ray`'s nearest hit, element `e` (scene id `id`) at distance `t`:
// returns the local radiance (emission + ambient, not yet weighted by
// ray.weight) and appends shadow, reflected and refracted rays to
// `spawned`. Only rays with a non-zero contribution are spawned.
Vec3 Shade(const ShadingContext& ctx, const RayWork& ray, const Element& e, ElementId id, double t,
           std::vector<RayWork>& spawned);

}  // namespace treeray
