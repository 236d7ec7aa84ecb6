#include "common/shading.h"

#include <cmath>

#include "common/optics.h"
#include "common/sampling.h"

namespace treeray {
namespace {

bool AnyAbove(const Vec3& w, double threshold) {
  return w.x > threshold || w.y > threshold || w.z > threshold;
}

}  // namespace

std::optional<Vec3> LightSampleTarget(const Light& light, size_t li, int s, uint32_t seed,
                                      uint32_t pixel, uint32_t sample, uint64_t path) {
  switch (light.type) {
    case Light::Type::kPoint:
      return light.position;
    case Light::Type::kDirectional:
      return std::nullopt;
    case Light::Type::kQuad:
      return QuadSampleTarget(light, QuadSamples(light, li, seed, pixel, sample, path), s);
  }
  return std::nullopt;
}

StratifiedSet QuadSamples(const Light& light, size_t li, uint32_t seed, uint32_t pixel,
                          uint32_t sample, uint64_t path) {
  return StratifiedSet(light.samples, HashKey(seed, pixel, sample, path, li));
}

Vec3 QuadSampleTarget(const Light& light, const StratifiedSet& samples, int s) {
  const glm::dvec2 ab = samples.At(s);
  return light.corner + ab.x * light.edge1 + ab.y * light.edge2;
}

void AimShadowRay(RayWork& r, const std::vector<Light>& lights, uint32_t seed) {
  const Light& light = lights[r.light];
  AimShadowRayAt(
      r, light, LightSampleTarget(light, r.light, r.light_sample, seed, r.pixel, r.sample, r.path));
}

void AimShadowRayAt(RayWork& r, const Light& light, const std::optional<Vec3>& target) {
  r.tmin = 0;
  if (!target) {
    r.dir = -light.direction;
    r.tmax = kInfinity;
    return;
  }
  const Vec3 to = *target - r.origin;
  const double dist = glm::length(to);
  // A light at the origin itself: nothing can lie between, an empty segment.
  r.dir = dist > 0 ? to / dist : Vec3(0, 0, 1);
  r.tmax = dist;
}

namespace {

// One hit being shaded: the local term, a shadow ray per light sample
// that lights the surface, and the reflected and refracted rays whose
// weights pass min_weight, all in the spec's double arithmetic.
struct HitShader {
  HitShader(const ShadingContext& ctx, const RayWork& ray, const Material& m, ElementId id,
            const SurfacePoint& sp, std::vector<RayWork>& spawned)
      : ctx(ctx), ray(ray), m(m), rs(ctx.settings), id(id), sp(sp), v(-ray.dir), spawned(spawned) {}

  // Where a ray leaving into (inward) or out of the element starts: the
  // same for every ray a hit spawns on that side (its shadow rays, its
  // reflected or refracted ray), so worked out once.
  const Vec3& OriginOnSide(bool inward) {
    if (!side_known[inward]) {
      side_origin[inward] = OffsetOriginOnSide(sp, inward);
      side_known[inward] = true;
    }
    return side_origin[inward];
  }
  // A shadow ray towards light `li`'s sample `sample` at `target`
  // (nullopt: a directional light), carrying `term`.
  void SpawnShadow(const Vec3& to_light, size_t li, int sample, const std::optional<Vec3>& target,
                   const Vec3& term) {
    RayWork s;
    s.type = RayType::kShadow;
    s.depth = ray.depth;
    s.pixel = ray.pixel;
    s.sample = ray.sample;
    s.path = ray.path;
    s.skip = id;
    s.inward = GoesInward(sp, to_light);
    s.origin = OriginOnSide(s.inward);
    s.light = static_cast<uint32_t>(li);
    s.light_sample = static_cast<uint16_t>(sample);
    AimShadowRayAt(s, (*ctx.lights)[li], target);  // the target found once, not again
    s.factor = term;
    s.weight = ray.weight * term;
    spawned.push_back(s);
  }
  // Light from one point (or direction) sample; contributes only when in
  // front of the surface and non-zero.
  void LightSample(const Vec3& l, double dist, const Vec3& color, Falloff falloff, size_t li, int s,
                   const std::optional<Vec3>& target) {
    const double ndotl = glm::dot(sp.n, l);
    if (ndotl <= 0) return;
    const double att =
        (falloff == Falloff::kInverseSquare && std::isfinite(dist)) ? 1 / (dist * dist) : 1.0;
    Vec3 brdf = m.diffuse * ndotl;
    if (m.specular != Vec3(0)) {
      const double rv = glm::dot(2 * ndotl * sp.n - l, v);
      if (rv > 0) brdf += m.specular * std::pow(rv, m.shininess);
    }
    const Vec3 term = color * att * brdf;
    if (term == Vec3(0) || ray.weight * term == Vec3(0)) return;
    SpawnShadow(l, li, s, target, term);
  }
  // Every light's samples.
  void DirectLight() {
    for (size_t li = 0; li < ctx.lights->size(); ++li) {
      const Light& light = (*ctx.lights)[li];
      switch (light.type) {
        case Light::Type::kPoint: {
          const Vec3 to = light.position - sp.p;
          const double dist = glm::length(to);
          if (dist > 0)
            LightSample(to / dist, dist, light.color, light.falloff, li, 0, light.position);
          break;
        }
        case Light::Type::kDirectional:
          LightSample(-light.direction, kInfinity, light.color, Falloff::kNone, li, 0,
                      std::nullopt);
          break;
        case Light::Type::kQuad: {
          const Vec3 color = light.color / static_cast<double>(light.samples);
          const StratifiedSet samples =
              QuadSamples(light, li, rs.seed, ray.pixel, ray.sample, ray.path);
          for (int s = 0; s < light.samples; ++s) {
            const Vec3 target = QuadSampleTarget(light, samples, s);
            const Vec3 to = target - sp.p;
            const double dist = glm::length(to);
            if (dist > 0) LightSample(to / dist, dist, color, light.falloff, li, s, target);
          }
          break;
        }
      }
    }
  }
  // A reflected or refracted ray, when its weight passes min_weight.
  void Spawn(RayType type, const Vec3& dir, const Vec3& factor, uint64_t branch) {
    // The spec's arithmetic, in double: the product of the effective
    // factors decides; the wire then carries it exactly (cluster/ray_wire.cc).
    const Vec3 weight = ray.weight * factor;
    if (!AnyAbove(weight, rs.min_weight)) return;
    RayWork r;
    r.type = type;
    r.depth = static_cast<uint8_t>(ray.depth + 1);
    r.pixel = ray.pixel;
    r.sample = ray.sample;
    r.path = ray.path * 3 + branch;
    r.skip = id;
    r.inward = GoesInward(sp, dir);
    r.origin = OriginOnSide(r.inward);
    r.dir = dir;
    r.factor = factor;
    r.weight = weight;
    spawned.push_back(r);
  }
  void Secondary() {
    const SplitWeights w =
        SplitReflectTransmit(m.reflect, m.transmit, m.fresnel, m.ior, sp.entering, ray.dir, sp.n);
    if (w.reflect != Vec3(0))
      Spawn(RayType::kReflected, glm::normalize(Reflect(ray.dir, sp.n)), w.reflect, 1);
    if (w.transmit != Vec3(0) && w.refracted_dir)
      Spawn(RayType::kRefracted, *w.refracted_dir, w.transmit, 2);
  }

  const ShadingContext& ctx;
  const RayWork& ray;
  const Material& m;
  const RenderSettings& rs;
  const ElementId id;
  const SurfacePoint& sp;
  const Vec3 v;
  std::vector<RayWork>& spawned;
  Vec3 side_origin[2];  // index: inward
  bool side_known[2] = {false, false};
};

}  // namespace

namespace {

// `base` with its maps sampled at a textured triangle's hit. The name is
// left out, so that nothing is allocated per hit.
Material Textured(const ShadingContext& ctx, const Material& base, const Element& e,
                  const ElementHit& hit) {
  Material m;
  m.diffuse = base.diffuse;
  m.specular = base.specular;
  m.shininess = base.shininess;
  m.reflect = base.reflect;
  m.transmit = base.transmit;
  m.ior = base.ior;
  m.fresnel = base.fresnel;
  m.emission = base.emission;
  const std::array<double, 2> uv = InterpolateUv(e.uv, hit.b1, hit.b2);
  // A map's transform moves the coordinate it samples at; without one the
  // coordinate is used as it is, not multiplied by 1 and added 0.
  auto at = [&uv](const UvTransform& x) { return x.identity() ? uv : x.Apply(uv); };
  // A node holds every texture its elements' maps name before a frame
  // starts (SlotHost::StartFrame), so none is missing here.
  auto held = [&](uint32_t k) -> const Texture* {
    return ctx.textures != nullptr && k < ctx.textures->size() ? (*ctx.textures)[k].get() : nullptr;
  };
  if (const Texture* t = base.base_map != kNoTexture ? held(base.base_map) : nullptr) {
    const auto [u, v] = at(base.base_uv);
    const Vec3 c = SampleTexture(*t, u, v);
    m.diffuse *= c;
    if (!base.base_map_diffuse_only) {
      m.reflect *= c;
      m.transmit *= c;
    }
  }
  if (const Texture* t = base.emission_map != kNoTexture ? held(base.emission_map) : nullptr) {
    const auto [u, v] = at(base.emission_uv);
    m.emission *= SampleTexture(*t, u, v);
  }
  return m;
}

}  // namespace

Vec3 Shade(const ShadingContext& ctx, const RayWork& ray, const Element& e, ElementId id, double t,
           std::vector<RayWork>& spawned) {
  const Material& stored = (*ctx.materials)[e.material];
  const RenderSettings& rs = ctx.settings;
  // The search found this hit with the same test, so it is found again;
  // the details (barycentrics, face) are recomputed rather than carried.
  RaySegment seg = SegmentOf(ray);
  seg.tmax = t;
  const ElementHit hit = IntersectElement(e, id, seg).value_or(ElementHit{t, 1.0 / 3, 1.0 / 3});
  const SurfacePoint sp = MakeSurfacePoint(e, ray.origin, ray.dir, hit);
  Material textured;
  const bool maps = stored.HasMaps() && e.has_uv;
  if (maps) textured = Textured(ctx, stored, e, hit);
  const Material& m = maps ? textured : stored;
  const Vec3 local = m.emission + rs.ambient * m.diffuse;
  HitShader shader(ctx, ray, m, id, sp, spawned);
  if (m.HasDirectLighting()) shader.DirectLight();
  if (ray.depth < rs.max_depth && (m.reflect != Vec3(0) || m.transmit != Vec3(0)))
    shader.Secondary();
  return local;
}

}  // namespace treeray
