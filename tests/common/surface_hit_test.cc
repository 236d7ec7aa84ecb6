#include "common/surface_hit.h"

#include <gtest/gtest.h>

#include <random>

#include "common/primitives.h"

namespace treeray {
namespace {

Element Tri(Vec3 a, Vec3 b, Vec3 c) {
  Element e;
  e.kind = ElementKind::kTriangle;
  e.v = {a, b, c};
  return e;
}

// Signed distance of p from the plane of e, in long double.
long double PlaneSide(const Element& e, const Vec3& p) {
  using L = long double;
  const L ax = e.v[1].x - (L)e.v[0].x, ay = e.v[1].y - (L)e.v[0].y, az = e.v[1].z - (L)e.v[0].z;
  const L bx = e.v[2].x - (L)e.v[0].x, by = e.v[2].y - (L)e.v[0].y, bz = e.v[2].z - (L)e.v[0].z;
  const L nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
  return nx * (p.x - (L)e.v[0].x) + ny * (p.y - (L)e.v[0].y) + nz * (p.z - (L)e.v[0].z);
}

// A new ray's origin lies strictly on the side it travels to, at every
// scale and distance from the origin (the offset follows the hit point's
// error bound, not a fixed epsilon), and hardly further than that.
TEST(OffsetOrigin, StrictlyOnTheTravelSideAtEveryScale) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (double scale : {1e-6, 1e-2, 1.0, 1e3, 1e6}) {
    for (double far : {0.0, 1e5}) {
      for (int i = 0; i < 300; ++i) {
        const Vec3 c = Vec3(far) + scale * Vec3(u(rng), u(rng), u(rng));
        const Element e =
            Tri(c + scale * Vec3(u(rng), u(rng), u(rng)), c + scale * Vec3(u(rng), u(rng), u(rng)),
                c + scale * Vec3(u(rng), u(rng), u(rng)));
        const Vec3 target = (e.v[0] + e.v[1] + e.v[2]) / 3.0;
        const Vec3 o = target + 3 * scale * glm::normalize(Vec3(u(rng), u(rng), u(rng)));
        const Vec3 d = glm::normalize(target - o);
        auto h = IntersectElement(e, 0, {o, d});
        if (!h) continue;  // edge-on
        const SurfacePoint sp = MakeSurfacePoint(e, o, d, *h);
        for (const Vec3& dir : {sp.ng, -sp.ng, glm::normalize(sp.ng + Vec3(0.3, -0.2, 0.1))}) {
          const Vec3 po = OffsetOrigin(sp, dir);
          const long double side = PlaneSide(e, po);
          EXPECT_TRUE(glm::dot(dir, sp.ng) * (e.flip_normal ? -1 : 1) * static_cast<double>(side) >
                      0)
              << "scale " << scale << " far " << far;
          EXPECT_LT(glm::length(po - sp.p), 1e-12 * (MaxAbsComponent(sp.p) + scale)) << scale;
        }
      }
    }
  }
}

TEST(OffsetOrigin, SphereAndBoxOriginsLeaveTheSurface) {
  Element s;
  s.kind = ElementKind::kSphere;
  s.v[0] = Vec3(1e5, -2e5, 3e5);
  s.radius = 1e-3;
  const Vec3 o = s.v[0] + Vec3(0.01, 0.002, 0.003);
  const Vec3 d = glm::normalize(s.v[0] - o);
  auto h = IntersectElement(s, 0, {o, d});
  ASSERT_TRUE(h);
  const SurfacePoint sp = MakeSurfacePoint(s, o, d, *h);
  auto dist = [&](const Vec3& p) {
    const long double x = p.x - (long double)s.v[0].x, y = p.y - (long double)s.v[0].y,
                      z = p.z - (long double)s.v[0].z;
    return std::sqrt(x * x + y * y + z * z);
  };
  EXPECT_GT(dist(OffsetOrigin(sp, sp.ng)), s.radius);
  EXPECT_LT(dist(OffsetOrigin(sp, -sp.ng)), s.radius);
  Element b;
  b.kind = ElementKind::kBox;
  b.v[0] = Vec3(-1e5, 0, 0);
  b.v[1] = Vec3(-1e5 + 1e-6, 1, 1);
  auto bh = IntersectElement(b, 0, {Vec3(-2e5, 0.5, 0.5), Vec3(1, 0, 0)});
  ASSERT_TRUE(bh);
  const SurfacePoint bp = MakeSurfacePoint(b, Vec3(-2e5, 0.5, 0.5), Vec3(1, 0, 0), *bh);
  EXPECT_EQ(bp.ng, Vec3(-1, 0, 0));
  EXPECT_LT(OffsetOrigin(bp, Vec3(-1, 0, 0)).x, b.v[0].x);
  EXPECT_GT(OffsetOrigin(bp, Vec3(1, 0, 0)).x, b.v[0].x);
}

// Rays aimed at the edges and the centre of a fan of triangles around one
// vertex, far from the origin, always hit one of them: the double test is
// watertight.
TEST(IntersectTriangle, FanIsWatertight) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0, 1);
  const Vec3 centre(1e5 + 0.123, -3e4, 7e3);
  std::vector<Vec3> rim;
  for (int k = 0; k < 7; ++k) {
    const double a = 2 * 3.141592653589793 * (k + 0.3 * u(rng)) / 7;
    rim.push_back(centre + Vec3(std::cos(a), std::sin(a), 0.2 * u(rng)));
  }
  int misses = 0;
  for (int r = 0; r < 20000; ++r) {
    const int k = r % 7;
    // A point on the shared edge centre -> rim[k], or the centre itself.
    const Vec3 target = r % 50 == 0 ? centre : centre + u(rng) * (rim[k] - centre);
    const Vec3 o = target + Vec3(2 * u(rng) - 1, 2 * u(rng) - 1, 3);
    const Vec3 d = glm::normalize(target - o);
    bool hit = false;
    for (int t = 0; t < 7 && !hit; ++t)
      hit = IntersectTriangle(o, d, centre, rim[t], rim[(t + 1) % 7], 0, kInfinity).has_value();
    misses += !hit;
  }
  EXPECT_EQ(misses, 0);
}

}  // namespace
}  // namespace treeray
