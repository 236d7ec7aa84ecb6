// Whitted shading (SCENE_FORMAT.md "Shading"): at a ray's nearest hit,
// the local terms and the secondary rays that the scene calls for. This is
// the one place the shading model lives; every node runs it at its hits.
#pragma once

#include <optional>
#include <vector>

#include "common/ray.h"
#include "common/sampling.h"
#include "common/scene.h"

namespace treeray {

// What a scene needs at every hit, shared by all nodes (lights and
// materials are broadcast).
struct ShadingContext {
  const std::vector<Material>* materials = nullptr;
  const std::vector<Light>* lights = nullptr;
  RenderSettings settings;
  // The textures materials' maps name, as this node holds them: every one
  // its elements use (SlotHost::StartFrame checks), the rest null.
  const TextureSet* textures = nullptr;
};

// Where sample `s` of light `li` lies for the ray of (pixel, sample, path):
// the same on every node, since lights are broadcast and quad samples are
// keyed by these; nullopt for a directional light, which has no position.
std::optional<Vec3> LightSampleTarget(const Light& light, size_t li, int s, uint32_t seed,
                                      uint32_t pixel, uint32_t sample, uint64_t path);
// The points of quad light `li` for the ray of (pixel, sample, path), all
// keyed alike: LightSampleTarget(light, li, s, ...) is
// QuadSampleTarget(light, QuadSamples(light, li, ...), s).
StratifiedSet QuadSamples(const Light& light, size_t li, uint32_t seed, uint32_t pixel,
                          uint32_t sample, uint64_t path);
Vec3 QuadSampleTarget(const Light& light, const StratifiedSet& samples, int s);

// Points shadow ray `r` (origin, light and light_sample set) at its light
// sample: its direction and tmax (the sample's distance; infinity for a
// directional light) follow from the origin alone, so a packet need not
// carry them.
void AimShadowRay(RayWork& r, const std::vector<Light>& lights, uint32_t seed);
// The same with the light sample's target already known (nullopt: a
// directional light).
void AimShadowRayAt(RayWork& r, const Light& light, const std::optional<Vec3>& target);

// Shades `ray`'s nearest hit, element `e` (scene id `id`) at distance `t`:
// returns the local radiance (emission + ambient, not yet weighted by
// ray.weight) and appends shadow, reflected and refracted rays to
// `spawned`. Only rays with a non-zero contribution are spawned.
Vec3 Shade(const ShadingContext& ctx, const RayWork& ray, const Element& e, ElementId id, double t,
           std::vector<RayWork>& spawned);

}  // namespace treeray
