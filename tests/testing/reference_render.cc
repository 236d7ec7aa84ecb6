#include "tests/testing/reference_render.h"

#include <cmath>
#include <optional>

namespace treeray::testing {
namespace {

using Real = long double;
struct V {
  Real x = 0, y = 0, z = 0;
  V() = default;
  V(Real a, Real b, Real c) : x(a), y(b), z(c) {}
  explicit V(const Vec3& v) : x(v.x), y(v.y), z(v.z) {}
  Real operator[](int i) const { return i == 0 ? x : i == 1 ? y : z; }
};
V operator+(V a, V b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V operator-(V a, V b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V operator*(Real s, V a) { return {s * a.x, s * a.y, s * a.z}; }
V Mul(V a, V b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
Real Dot(V a, V b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V Cross(V a, V b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
Real Len(V a) { return std::sqrt(Dot(a, a)); }
V Unit(V a) { return (1 / Len(a)) * a; }
Real MaxAbs(V a) { return std::max({std::fabs(a.x), std::fabs(a.y), std::fabs(a.z)}); }
bool Any(V a, Real th) { return a.x > th || a.y > th || a.z > th; }

struct Found {
  Real t;
  size_t element;
  V ng;  // outward (sphere, box) or by winding (triangle), unit
};

// Möller-Trumbore, edges inclusive.
std::optional<Real> HitTriangle(V o, V d, const Element& e) {
  const V a(e.v[0]), b(e.v[1]), c(e.v[2]);
  const V e1 = b - a, e2 = c - a, p = Cross(d, e2);
  const Real det = Dot(e1, p);
  if (det == 0) return std::nullopt;
  const V s = o - a;
  const Real u = Dot(s, p) / det;
  const V q = Cross(s, e1);
  const Real v = Dot(d, q) / det;
  if (u < 0 || v < 0 || u + v > 1) return std::nullopt;
  return Dot(e2, q) / det;
}

// Both roots of |o + t d - c| = r, nearest first.
std::optional<std::pair<Real, Real>> SphereRoots(V o, V d, const Element& e) {
  const V f = o - V(e.v[0]);
  const Real r = e.radius, a = Dot(d, d), b = Dot(f, d), cc = Dot(f, f) - r * r;
  const Real disc = b * b - a * cc;
  if (disc < 0) return std::nullopt;
  const Real q = -b - std::copysign(std::sqrt(disc), b);
  Real t0 = q / a, t1 = q != 0 ? cc / q : t0;
  if (t0 > t1) std::swap(t0, t1);
  return std::make_pair(t0, t1);
}

std::optional<std::pair<Real, Real>> BoxSpan(V o, V d, const Element& e, int* enter_axis,
                                             int* exit_axis) {
  Real lo = -INFINITY, hi = INFINITY;
  for (int a = 0; a < 3; ++a) {
    const Real mn = e.v[0][a], mx = e.v[1][a];
    if (d[a] == 0) {
      if (o[a] < mn || o[a] > mx) return std::nullopt;
      continue;
    }
    Real t0 = (mn - o[a]) / d[a], t1 = (mx - o[a]) / d[a];
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > lo) lo = t0, *enter_axis = a;
    if (t1 < hi) hi = t1, *exit_axis = a;
  }
  if (lo > hi) return std::nullopt;
  return std::make_pair(lo, hi);
}

class Tracer {
 public:
  explicit Tracer(const Scene& s) : s_(s) {}

  // Nearest hit in (0, tmax) (or any one, for shadows) of the ray from o
  // that leaves element `from` (inward: into it; convex elements are not
  // met again leaving outward, triangles never).
  std::optional<Found> Nearest(V o, V d, size_t from, bool inward, Real tmax, bool any) const {
    std::optional<Found> best;
    for (size_t i = 0; i < s_.elements.size(); ++i) {
      const Element& e = s_.elements[i];
      const bool own = i == from;
      Real t = -1;
      V ng;
      if (e.kind == ElementKind::kTriangle) {
        if (own) continue;
        auto h = HitTriangle(o, d, e);
        if (!h || !(*h > 0)) continue;
        t = *h;
        ng = Unit(Cross(V(e.v[1]) - V(e.v[0]), V(e.v[2]) - V(e.v[0])));
        if (e.flip_normal) ng = -1 * ng;
      } else if (e.kind == ElementKind::kSphere) {
        if (own && !inward) continue;
        auto r = SphereRoots(o, d, e);
        if (!r) continue;
        t = !own && r->first > 0 ? r->first : r->second;
        if (!(t > 0)) continue;
        ng = Unit(o + t * d - V(e.v[0]));
      } else {
        if (own && !inward) continue;
        int ea = 0, xa = 0;
        auto sp = BoxSpan(o, d, e, &ea, &xa);
        if (!sp) continue;
        const bool exit = own || !(sp->first > 0);
        t = exit ? sp->second : sp->first;
        if (!(t > 0)) continue;
        const int a = exit ? xa : ea;
        ng = V(0, 0, 0);
        const Real sign = (exit == (d[a] > 0)) ? 1 : -1;
        ng = a == 0 ? V(sign, 0, 0) : a == 1 ? V(0, sign, 0) : V(0, 0, sign);
      }
      if (!(t < tmax)) continue;
      if (!best || t < best->t || (t == best->t && i < best->element)) best = Found{t, i, ng};
      if (any) return best;
    }
    return best;
  }

  V Radiance(V o, V d, size_t from, bool inward, int depth, V weight) const {
    auto hit = Nearest(o, d, from, inward, INFINITY, false);
    if (!hit) return V(s_.render.background);
    const Element& e = s_.elements[hit->element];
    const Material& m = s_.materials[e.material];
    const V p = o + hit->t * d;
    const V ng = hit->ng;
    const bool entering = Dot(d, ng) < 0;
    const V n = entering ? ng : -1 * ng;
    const V v = -1 * d;
    V L = V(m.emission) + Mul(V(s_.render.ambient), V(m.diffuse));
    // New rays start 1e-15 of the hit's magnitude off the surface, on the
    // side they go to: far above long double rounding, far below any
    // feature of the test scenes.
    const Real eps = 1e-15L * std::max(MaxAbs(p), Real(1e-300));
    auto start = [&](V dir) { return p + ((Dot(dir, ng) >= 0 ? eps : -eps)) * ng; };
    for (const Light& light : s_.lights) {
      V l;
      Real dist;
      if (light.type == Light::Type::kPoint) {
        const V to = V(light.position) - p;
        dist = Len(to);
        l = (1 / dist) * to;
      } else {
        l = -1 * Unit(V(light.direction));
        dist = INFINITY;
      }
      const Real ndotl = Dot(n, l);
      if (!(ndotl > 0)) continue;
      const V so = start(l);
      const Real smax = std::isinf(dist) ? dist : Dot(V(light.position) - so, l);
      const bool in = Dot(l, ng) < 0;
      if (Nearest(so, l, hit->element, in, smax, true)) continue;
      const Real att =
          light.falloff == Falloff::kInverseSquare && std::isfinite(dist) ? 1 / (dist * dist) : 1;
      V brdf = ndotl * V(m.diffuse);
      const Real rv = Dot(2 * ndotl * n - l, v);
      if (rv > 0 && (m.specular.x > 0 || m.specular.y > 0 || m.specular.z > 0))
        brdf = brdf + std::pow(rv, Real(m.shininess)) * V(m.specular);
      L = L + att * Mul(V(light.color), brdf);
    }
    if (depth >= s_.render.max_depth) return L;
    V refl(m.reflect), trans(m.transmit);
    const Real c = -Dot(d, n);
    const Real eta = entering ? 1 / Real(m.ior) : Real(m.ior);
    const Real k = 1 - eta * eta * (1 - c * c);
    std::optional<V> refr_dir;
    if (trans.x > 0 || trans.y > 0 || trans.z > 0) {
      if (k < 0) {
        refl = refl + trans;
        trans = V(0, 0, 0);
      } else {
        refr_dir = Unit(eta * d + (eta * c - std::sqrt(k)) * n);
        if (m.fresnel) {
          const Real ct = std::sqrt(k);
          const Real rs = (eta * c - ct) / (eta * c + ct), rp = (c - eta * ct) / (c + eta * ct);
          const Real F = (rs * rs + rp * rp) / 2;
          refl = refl + F * trans;
          trans = (1 - F) * trans;
        }
      }
    }
    if (refl.x > 0 || refl.y > 0 || refl.z > 0) {
      const V w = Mul(weight, refl);
      if (Any(w, s_.render.min_weight)) {
        const V rd = Unit(d - 2 * Dot(d, n) * n);
        L = L + Mul(refl, Radiance(start(rd), rd, hit->element, Dot(rd, ng) < 0, depth + 1, w));
      }
    }
    if (refr_dir && (trans.x > 0 || trans.y > 0 || trans.z > 0)) {
      const V w = Mul(weight, trans);
      if (Any(w, s_.render.min_weight))
        L = L + Mul(trans, Radiance(start(*refr_dir), *refr_dir, hit->element,
                                    Dot(*refr_dir, ng) < 0, depth + 1, w));
    }
    return L;
  }

 private:
  const Scene& s_;
};

}  // namespace

absl::StatusOr<Image> ReferenceRender(const Scene& scene) {
  if (scene.render.spp != 1) return absl::InvalidArgumentError("reference: spp 1 only");
  for (const Light& l : scene.lights)
    if (l.type == Light::Type::kQuad)
      return absl::InvalidArgumentError("reference: no quad lights");
  for (const Element& e : scene.elements)
    if (e.smooth) return absl::InvalidArgumentError("reference: flat triangles only");
  const CameraSpec& cam = scene.camera;
  const V eye(cam.position);
  const V f = Unit(V(cam.look_at) - eye), r = Unit(Cross(f, V(cam.up))), u = Cross(r, f);
  const Real h = std::tan(Real(cam.vfov_deg) * 3.14159265358979323846264338327950288L / 360);
  const int w = scene.image.width, ht = scene.image.height;
  const Real a = Real(w) / ht;
  Tracer tracer(scene);
  Image img;
  img.width = w;
  img.height = ht;
  img.pixels.resize(static_cast<size_t>(w) * ht);
  for (int j = 0; j < ht; ++j)
    for (int i = 0; i < w; ++i) {
      const Real x = i + 0.5L, y = j + 0.5L;
      const V d = Unit(f + ((2 * x / w - 1) * h * a) * r + ((1 - 2 * y / ht) * h) * u);
      const V L = tracer.Radiance(eye, d, static_cast<size_t>(-1), false, 0, V(1, 1, 1));
      img.pixels[static_cast<size_t>(j) * w + i] = Vec3(double(L.x), double(L.y), double(L.z));
    }
  return img;
}

}  // namespace treeray::testing
