#include "common/shading.h"

#include <cmath>

#include "common/optics.h"
#include "common/primitives.h"
#include "common/sampling.h"

namespace treeray {
namespace {

// Float (Embree) error grows with the coordinates' magnitude: ~2^-24 per
// operation; 2^-21 leaves a margin of 8 over one rounding.
constexpr double kTriangleOffset = 0x1.0p-21;
// Spheres and boxes are solved in double from a double origin.
constexpr double kAnalyticOffset = 1e-11;

bool AnyAbove(const Vec3& w, double threshold) {
  return w.x > threshold || w.y > threshold || w.z > threshold;
}

}  // namespace

SurfacePoint MakeSurfacePoint(const Element& e, const Vec3& origin, const Vec3& dir,
                              const Hit& hit) {
  SurfacePoint sp;
  switch (e.kind) {
    case ElementKind::kTriangle: {
      const double u = hit.u, v = hit.v;
      sp.p = (1 - u - v) * e.v[0] + u * e.v[1] + v * e.v[2];
      sp.ng = glm::normalize(glm::cross(e.v[1] - e.v[0], e.v[2] - e.v[0]));
      if (e.flip_normal) sp.ng = -sp.ng;
      break;
    }
    case ElementKind::kSphere:
      sp.p = origin + hit.t * dir;
      sp.ng = glm::normalize(sp.p - e.v[0]);
      break;
    case ElementKind::kBox: {
      sp.p = origin + hit.t * dir;
      auto bh = IntersectBox(origin, dir, e.v[0], e.v[1], std::nextafter(hit.t, -kInfinity),
                             std::nextafter(hit.t, kInfinity));
      const int axis = bh ? bh->axis : 0;
      sp.ng = Vec3(0);
      const double mid = 0.5 * (e.v[0][axis] + e.v[1][axis]);
      sp.ng[axis] = sp.p[axis] >= mid ? 1.0 : -1.0;
      break;
    }
  }
  sp.entering = glm::dot(dir, sp.ng) < 0;
  const Vec3 nf = sp.entering ? sp.ng : -sp.ng;
  sp.n = nf;
  if (e.kind == ElementKind::kTriangle && e.smooth) {
    const double u = hit.u, v = hit.v;
    Vec3 ns = (1 - u - v) * e.n[0] + u * e.n[1] + v * e.n[2];
    const double len = glm::length(ns);
    if (len > 0 && std::isfinite(len)) {
      ns /= len;
      if (glm::dot(ns, nf) < 0) ns = -ns;
      if (glm::dot(ns, -dir) > 0) sp.n = ns;
    }
  }
  return sp;
}

Vec3 OffsetOrigin(const SurfacePoint& sp, const Vec3& dir, ElementKind kind,
                  const Vec3& incoming_origin) {
  const double scale = kind == ElementKind::kTriangle
                           ? kTriangleOffset * MaxAbsComponent(sp.p)
                           : kAnalyticOffset * (MaxAbsComponent(sp.p) + MaxAbsComponent(incoming_origin));
  const double side = glm::dot(dir, sp.ng) >= 0 ? 1.0 : -1.0;
  return sp.p + (side * scale) * sp.ng;
}

Vec3 Shade(const ShadingContext& ctx, const RayWork& ray, const Element& e, const Hit& hit,
           std::vector<RayWork>& spawned) {
  const Material& m = (*ctx.materials)[e.material];
  const RenderSettings& rs = ctx.settings;
  const SurfacePoint sp = MakeSurfacePoint(e, ray.origin, ray.dir, hit);
  const Vec3 v = -ray.dir;
  const Vec3 local = m.emission + rs.ambient * m.diffuse;

  auto spawn_shadow = [&](const Vec3& to_light, double dist, const Vec3& term) {
    RayWork s;
    s.type = RayType::kShadow;
    s.depth = ray.depth;
    s.pixel = ray.pixel;
    s.sample = ray.sample;
    s.path = ray.path;
    s.skip = e.kind == ElementKind::kTriangle ? hit.element : kNoElement;
    s.origin = OffsetOrigin(sp, to_light, e.kind, ray.origin);
    s.dir = to_light;
    s.tmin = 0;
    s.tmax = std::isinf(dist) ? kInfinity : glm::dot(sp.p + dist * to_light - s.origin, to_light);
    s.factor = term;
    s.weight = ray.weight * term;
    spawned.push_back(s);
  };
  // Light from one point (or direction) sample; contributes only when in
  // front of the surface and non-zero.
  auto light_sample = [&](const Vec3& l, double dist, const Vec3& color, Falloff falloff) {
    const double ndotl = glm::dot(sp.n, l);
    if (ndotl <= 0) return;
    const double att = (falloff == Falloff::kInverseSquare && std::isfinite(dist)) ? 1 / (dist * dist) : 1.0;
    Vec3 brdf = m.diffuse * ndotl;
    if (m.specular != Vec3(0)) {
      const double rv = glm::dot(2 * ndotl * sp.n - l, v);
      if (rv > 0) brdf += m.specular * std::pow(rv, m.shininess);
    }
    const Vec3 term = color * att * brdf;
    if (term == Vec3(0) || ray.weight * term == Vec3(0)) return;
    spawn_shadow(l, dist, term);
  };

  if (m.HasDirectLighting()) {
    for (size_t li = 0; li < ctx.lights->size(); ++li) {
      const Light& light = (*ctx.lights)[li];
      switch (light.type) {
        case Light::Type::kPoint: {
          const Vec3 to = light.position - sp.p;
          const double dist = glm::length(to);
          if (dist > 0) light_sample(to / dist, dist, light.color, light.falloff);
          break;
        }
        case Light::Type::kDirectional:
          light_sample(-light.direction, kInfinity, light.color, Falloff::kNone);
          break;
        case Light::Type::kQuad: {
          const Vec3 color = light.color / static_cast<double>(light.samples);
          const uint64_t key = HashKey(rs.seed, ray.pixel, ray.sample, ray.path, li);
          for (int s = 0; s < light.samples; ++s) {
            const glm::dvec2 ab = StratifiedSample(s, light.samples, key);
            const Vec3 to = light.corner + ab.x * light.edge1 + ab.y * light.edge2 - sp.p;
            const double dist = glm::length(to);
            if (dist > 0) light_sample(to / dist, dist, color, light.falloff);
          }
          break;
        }
      }
    }
  }

  if (ray.depth < rs.max_depth && (m.reflect != Vec3(0) || m.transmit != Vec3(0))) {
    const SplitWeights w =
        SplitReflectTransmit(m.reflect, m.transmit, m.fresnel, m.ior, sp.entering, ray.dir, sp.n);
    auto spawn = [&](RayType type, const Vec3& dir, const Vec3& factor, uint64_t branch) {
      const Vec3 weight = ray.weight * factor;
      if (!AnyAbove(weight, rs.min_weight)) return;
      RayWork r;
      r.type = type;
      r.depth = static_cast<uint8_t>(ray.depth + 1);
      r.pixel = ray.pixel;
      r.sample = ray.sample;
      r.path = ray.path * 3 + branch;
      r.skip = e.kind == ElementKind::kTriangle ? hit.element : kNoElement;
      r.origin = OffsetOrigin(sp, dir, e.kind, ray.origin);
      r.dir = dir;
      r.factor = factor;
      r.weight = weight;
      spawned.push_back(r);
    };
    if (w.reflect != Vec3(0)) spawn(RayType::kReflected, glm::normalize(Reflect(ray.dir, sp.n)), w.reflect, 1);
    if (w.transmit != Vec3(0) && w.refracted_dir) spawn(RayType::kRefracted, *w.refracted_dir, w.transmit, 2);
  }
  return local;
}

}  // namespace treeray
