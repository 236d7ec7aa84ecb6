#include "common/intersector.h"

#include <gtest/gtest.h>

#include <deque>
#include <numeric>
#include <random>

namespace treeray {
namespace {

Element Tri(Vec3 a, Vec3 b, Vec3 c, MaterialId m = 0) {
  Element e;
  e.kind = ElementKind::kTriangle;
  e.v = {a, b, c};
  e.material = m;
  return e;
}
Element Sphere(Vec3 c, double r, MaterialId m = 0) {
  Element e;
  e.kind = ElementKind::kSphere;
  e.v[0] = c;
  e.radius = r;
  e.material = m;
  return e;
}
Element BoxEl(Vec3 lo, Vec3 hi) {
  Element e;
  e.kind = ElementKind::kBox;
  e.v[0] = lo;
  e.v[1] = hi;
  return e;
}

class IntersectorTest : public ::testing::Test {
 protected:
  // Over the entries `ids` of a store holding `els` (element i has id i);
  // the store lives as long as the test.
  std::unique_ptr<ElementIntersector> Build(const std::vector<Element>& els,
                                            std::vector<ElementId> ids = {}) {
    if (ids.empty()) {
      ids.resize(els.size());
      std::iota(ids.begin(), ids.end(), 0);
    }
    ElementStore& store = stores_.emplace_back();
    for (size_t i = 0; i < els.size(); ++i) store.Add(static_cast<ElementId>(i), els[i]);
    auto dev = EmbreeDevice::Create();
    EXPECT_TRUE(dev.ok()) << dev.status();
    auto x = ElementIntersector::Build(*dev, store, std::vector<uint32_t>(ids.begin(), ids.end()));
    EXPECT_TRUE(x.ok()) << x.status();
    return std::move(x).value();
  }
  std::deque<ElementStore> stores_;
};

TEST_F(IntersectorTest, TieBreaksOnElementId) {
  // Ten copies of one triangle and ten of one sphere, in shuffled id order
  // in the build: the smallest id always wins.
  std::vector<Element> els;
  for (int i = 0; i < 10; ++i) els.push_back(Tri(Vec3(-1, -1, 0), Vec3(1, -1, 0), Vec3(0, 1, 0)));
  for (int i = 0; i < 10; ++i) els.push_back(Sphere(Vec3(0, 0, 5), 1));
  std::vector<ElementId> tri_ids(10), sph_ids(10);
  std::iota(tri_ids.begin(), tri_ids.end(), 0);
  std::iota(sph_ids.begin(), sph_ids.end(), 10);
  std::mt19937 rng(3);
  for (int round = 0; round < 5; ++round) {
    std::shuffle(tri_ids.begin(), tri_ids.end(), rng);
    std::shuffle(sph_ids.begin(), sph_ids.end(), rng);
    auto tris = Build(els, tri_ids);
    auto sph = Build(els, sph_ids);
    for (double x : {-0.3, 0.0, 0.2}) {
      Hit h = tris->Nearest({Vec3(x, 0, -3), Vec3(0, 0, 1)});
      ASSERT_TRUE(h.valid());
      EXPECT_EQ(h.element, 0u);
      Hit s = sph->Nearest({Vec3(x, 0, 0), Vec3(0, 0, 1)});
      ASSERT_TRUE(s.valid());
      EXPECT_EQ(s.element, 10u);
      EXPECT_DOUBLE_EQ(s.t, 5 - std::sqrt(1 - x * x));
    }
  }
}

TEST_F(IntersectorTest, NearestAcrossKinds) {
  std::vector<Element> els = {Tri(Vec3(-5, -5, 10), Vec3(5, -5, 10), Vec3(0, 5, 10)),
                              Sphere(Vec3(0, 0, 6), 1), BoxEl(Vec3(-1, -1, 2), Vec3(1, 1, 3))};
  auto x = Build(els);
  Hit h = x->Nearest({Vec3(0), Vec3(0, 0, 1)});
  EXPECT_EQ(h.element, 2u);
  EXPECT_DOUBLE_EQ(h.t, 2);
  h = x->Nearest({Vec3(0), Vec3(0, 0, 1), 3.5, kInfinity});
  EXPECT_EQ(h.element, 1u);
  h = x->Nearest({Vec3(0), Vec3(0, 0, 1), 7.5, kInfinity});
  EXPECT_EQ(h.element, 0u);
  EXPECT_FALSE(x->Nearest({Vec3(0), Vec3(0, 0, 1), 0, 1.9}).valid());
  EXPECT_TRUE(x->Occluded({Vec3(0), Vec3(0, 0, 1), 0, 2.5}));
  EXPECT_FALSE(x->Occluded({Vec3(0), Vec3(0, 0, 1), 0, 1.5}));
  EXPECT_FALSE(x->Occluded({Vec3(0), Vec3(0, 0, -1)}));
}

TEST_F(IntersectorTest, RaysAlongAxesAndAxisAlignedTriangles) {
  // A triangle in the plane x = 2, hit by a ray with two zero components.
  std::vector<Element> els = {Tri(Vec3(2, -1, -1), Vec3(2, 1, -1), Vec3(2, 0, 1))};
  auto x = Build(els);
  Hit h = x->Nearest({Vec3(0), Vec3(1, 0, 0)});
  ASSERT_TRUE(h.valid());
  EXPECT_NEAR(h.t, 2, 1e-6);
  EXPECT_FALSE(x->Nearest({Vec3(0), Vec3(0, 1, 0)}).valid());
}

TEST_F(IntersectorTest, SkipsTheTriangleARayLeaves) {
  std::vector<Element> els = {Tri(Vec3(-1, 0, -1), Vec3(1, 0, -1), Vec3(0, 0, 1)),
                              Tri(Vec3(-1, 1, -1), Vec3(1, 1, -1), Vec3(0, 1, 1))};
  auto x = Build(els);
  // A ray starting on triangle 0 (t = 0 there) going up finds triangle 1.
  Hit h = x->Nearest({Vec3(0, 0, 0), Vec3(0, 1, 0), 0, kInfinity, 0});
  EXPECT_EQ(h.element, 1u);
  EXPECT_FALSE(x->Occluded({Vec3(0, 0, 0), Vec3(0, -1, 0), 0, kInfinity, 0}));
}

// A triangle large for its distance from the origin is covered in
// pieces, at most 64 of them (two covers each for a sliver): a thin
// triangle 2e5 long through the camera costs a bounded number of covers,
// and its hits along its whole length are still found exactly, as are a
// huge tilted quad's near the origin and far out.
TEST_F(IntersectorTest, HugeTrianglesNearTheOriginAreCoveredInBoundedPieces) {
  std::vector<Element> thin = {Tri(Vec3(-1e5, 0, 0), Vec3(1e5, 0, 0), Vec3(0, 1e-3, 0))};
  auto x = Build(thin);
  EXPECT_LE(x->cover_count(), 2u * 64);
  EXPECT_GT(x->cover_count(), 1u);
  for (const double at : {-9e4, -50.0, -0.5, 0.0, 0.25, 3.0, 7e4}) {
    const double y = 0.5e-3 * (1 - std::abs(at) / 1e5);  // inside: half its height there
    const Hit h = x->Nearest({Vec3(at, y, 2), Vec3(0, 0, -1)});
    ASSERT_TRUE(h.valid()) << at;
    EXPECT_EQ(h.t, 2) << at;
  }
  const Vec3 n = glm::normalize(Vec3(0.35, 0.45, 0.82)),
             a = glm::normalize(glm::cross(n, Vec3(0, 1, 0))), b = glm::cross(n, a), q(0, 0, -2.5);
  const Vec3 c0 = q - 1e5 * a - 1e5 * b, c1 = q + 1e5 * a - 1e5 * b, c2 = q + 1e5 * a + 1e5 * b,
             c3 = q - 1e5 * a + 1e5 * b;
  auto quad = Build({Tri(c0, c1, c2), Tri(c0, c2, c3)});
  EXPECT_LE(quad->cover_count(), 2u * 2 * 64);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 200; ++i) {
    const Vec3 o(u(rng), u(rng), 6 + u(rng));
    const Vec3 d = glm::normalize(q + 3.0 * (u(rng) * a + u(rng) * b) * (i % 2 ? 1.0 : 1e3) - o);
    const Hit h = quad->Nearest({o, d});
    ASSERT_TRUE(h.valid()) << i;
    // The plane's t, in double (its corners at 1e5 hold it to ~1e-11).
    const double t = glm::dot(q - o, n) / glm::dot(d, n);
    EXPECT_NEAR(h.t, t, 1e-10 * (t + 10)) << i;
  }
}

TEST_F(IntersectorTest, GrazingRayOnNeedleTriangles) {
  // A 20 x 5005 floor of two needle triangles, seen 0.25 above it from far.
  std::vector<Element> els = {Tri(Vec3(-10, 0, 0), Vec3(10, 0, 0), Vec3(10, 0, -5005)),
                              Tri(Vec3(-10, 0, 0), Vec3(10, 0, -5005), Vec3(-10, 0, -5005))};
  auto x = Build(els);
  int hits = 0;
  for (int i = 1; i <= 200; ++i) {
    const double z = -20.0 * i;  // points up to 4000 away
    const Vec3 o(0.1, 0.25, 0), target(0.37, 0, z);
    const Vec3 d = glm::normalize(target - o);
    Hit h = x->Nearest({o, d});
    ASSERT_TRUE(h.valid()) << "z=" << z;
    EXPECT_NEAR(h.t, glm::length(target - o), 1e-3 * glm::length(target - o));
    ++hits;
  }
  EXPECT_EQ(hits, 200);
}

TEST_F(IntersectorTest, TinyObjectsNearLocalOrigin) {
  const double s = 1e-4;
  std::vector<Element> els = {Tri(Vec3(-s, -s, 3 * s), Vec3(s, -s, 3 * s), Vec3(0, s, 3 * s)),
                              Sphere(Vec3(0, 0, 10 * s), s)};
  auto x = Build(els);
  Hit h = x->Nearest({Vec3(0), Vec3(0, 0, 1)});
  EXPECT_EQ(h.element, 0u);
  EXPECT_NEAR(h.t, 3 * s, 1e-10);
  h = x->Nearest({Vec3(0, 0, 5 * s), Vec3(0, 0, 1)});
  EXPECT_EQ(h.element, 1u);
  EXPECT_NEAR(h.t, 4 * s, 1e-15);
}

// Embree proposes, double decides: a triangle a billionth behind a sphere
// (far inside one float ulp of t = 5) must not win, one a billionth in
// front must; exactly on the plane of the light's distance, it does not
// shadow (the interval to the light is open).
TEST_F(IntersectorTest, DoubleDecidesWithinAFloatUlp) {
  for (double dz : {-1e-9, 1e-9}) {
    std::vector<Element> els = {Tri(Vec3(-1, -1, 5 + dz), Vec3(1, -1, 5 + dz), Vec3(0, 1, 5 + dz)),
                                Sphere(Vec3(0, 0, 6), 1)};
    auto x = Build(els);
    Hit h = x->Nearest({Vec3(0), Vec3(0, 0, 1)});
    EXPECT_EQ(h.element, dz < 0 ? 0u : 1u) << dz;
    EXPECT_EQ(h.t, dz < 0 ? 5 + dz : 5.0) << dz;
    // The triangle alone as an occluder of a light at distance 5.
    const std::vector<Element> alone = {els[0]};  // outlives the intersector
    auto tri = Build(alone);
    EXPECT_EQ(tri->Occluded({Vec3(0), Vec3(0, 0, 1), 0, 5}), dz < 0) << dz;
  }
  const std::vector<Element> plane = {Tri(Vec3(-1, -1, 5), Vec3(1, -1, 5), Vec3(0, 1, 5))};
  auto on = Build(plane);
  EXPECT_FALSE(on->Occluded({Vec3(0), Vec3(0, 0, 1), 0, 5}));
  EXPECT_TRUE(on->Occluded({Vec3(0), Vec3(0, 0, 1), 0, std::nextafter(5.0, 6.0)}));
}

// A ray leaving a sphere or box outward cannot meet it again; going in,
// it meets only the far side, however close the origin is to the surface.
TEST_F(IntersectorTest, ConvexElementsLeftOutwardAreNotHitAgain) {
  const std::vector<Element> els = {Sphere(Vec3(0), 1), BoxEl(Vec3(3, -1, -1), Vec3(5, 1, 1))};
  auto x = Build(els);
  const Vec3 on_sphere(1, 0, 0), on_box(3, 0, 0);
  EXPECT_FALSE(x->Nearest({on_sphere, Vec3(0, 1, 0), 0, kInfinity, 0, false}).valid());
  Hit in = x->Nearest({on_sphere, Vec3(-1, 0, 0), 0, kInfinity, 0, true});
  EXPECT_EQ(in.element, 0u);
  EXPECT_DOUBLE_EQ(in.t, 2);
  EXPECT_FALSE(x->Nearest({on_box, Vec3(0, 1, 0), 0, kInfinity, 1, false}).valid());
  Hit through = x->Nearest({on_box, Vec3(1, 0, 0), 0, kInfinity, 1, true});
  EXPECT_EQ(through.element, 1u);
  EXPECT_DOUBLE_EQ(through.t, 2);
}

// The property every layout relies on: the nearest hit is the (t, id)
// minimum of the exact element test over all elements, whether the
// elements sit in one intersector or are split over several and the best
// is passed along (as a packet carries it from slot to slot).
// The brute force the intersector must equal: the nearest hit of `ray`
// over elements `ids` in (t, id) order, and whether any lies on the open
// interval (tmin, tmax).
Hit BruteNearest(const std::vector<Element>& els, const std::vector<ElementId>& ids,
                 const RaySegment& ray) {
  Hit best;
  for (ElementId id : ids)
    if (auto h = IntersectElement(els[id], id, ray);
        h && (h->t < best.t || (h->t == best.t && id < best.element)))
      best = Hit{h->t, id};
  return best;
}
bool BruteOccluded(const std::vector<Element>& els, const std::vector<ElementId>& ids,
                   const RaySegment& shadow) {
  RaySegment open = shadow;
  open.tmax = std::nextafter(shadow.tmax, 0.0);
  for (ElementId id : ids)
    if (IntersectElement(els[id], id, open)) return true;
  return false;
}

TEST_F(IntersectorTest, NearestIsTheExactMinimumOnEveryPartition) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  auto rv = [&] { return Vec3(u(rng), u(rng), u(rng)); };
  for (double scale : {1e-4, 1.0, 1e5}) {
    const Vec3 shift = scale > 1 ? Vec3(3e5, -2e5, 1e5) : Vec3(0);
    std::vector<Element> els;
    for (int i = 0; i < 120; ++i) {
      const Vec3 c = shift + scale * 2.0 * rv();
      const int kind = i % 4;
      if (kind == 0 || kind == 1) {
        Element t = Tri(c + scale * 0.5 * rv(), c + scale * 0.5 * rv(), c + scale * 0.5 * rv());
        els.push_back(t);
        if (kind == 1) {  // a nearly coplanar twin, 1e-9 of the size behind
          const Vec3 n = glm::normalize(glm::cross(t.v[1] - t.v[0], t.v[2] - t.v[0]));
          for (Vec3& p : t.v) p -= 1e-9 * scale * n;
          els.push_back(t);
        }
      } else if (kind == 2) {
        els.push_back(Sphere(c, scale * (0.05 + 0.3 * std::abs(u(rng)))));
        if (i % 8 == 2) els.push_back(els.back());  // a coincident copy
      } else {
        const Vec3 h = scale * Vec3(0.05) + scale * 0.3 * glm::abs(rv());
        els.push_back(BoxEl(c - h, c + h));
      }
    }
    std::vector<ElementId> all(els.size());
    std::iota(all.begin(), all.end(), 0);
    auto whole = Build(els, all);
    std::vector<std::vector<ElementId>> parts(3);
    for (ElementId id : all) parts[rng() % 3].push_back(id);
    std::vector<std::unique_ptr<ElementIntersector>> slots;
    for (auto& p : parts)
      if (!p.empty()) slots.push_back(Build(els, p));
    int hits = 0;
    for (int r = 0; r < 3000; ++r) {
      // Most rays aimed at an element's box, near its edges as often as not.
      const Vec3 o = shift + scale * 4.0 * rv();
      Vec3 d = glm::normalize(rv());
      if (r % 3 != 0) {
        const Box b = els[rng() % els.size()].Bounds();
        d = glm::normalize(b.Center() + 0.6 * (b.hi - b.lo) * rv() - o);
      }
      RaySegment ray{o, d};
      const Hit brute_hit = BruteNearest(els, all, ray);
      const double bt = brute_hit.t;
      const ElementId best = brute_hit.element;
      const Hit one = whole->Nearest(ray);
      Hit chained;
      for (const auto& s : slots)
        if (Hit h = s->Nearest(ray, chained.t, chained.element); h.valid()) chained = h;
      ASSERT_EQ(one.element, best) << "scale " << scale << " ray " << r;
      ASSERT_EQ(chained.element, best) << "scale " << scale << " ray " << r;
      if (best != kNoElement) {
        ASSERT_EQ(one.t, bt);
        ASSERT_EQ(chained.t, bt);
        ++hits;
      }
      RaySegment shadow = ray;
      shadow.tmax = best != kNoElement ? bt : 10 * scale;
      bool any = false;
      for (const auto& s : slots) any = any || s->Occluded(shadow);
      const bool brute = BruteOccluded(els, all, shadow);
      ASSERT_EQ(any, brute) << "scale " << scale << " ray " << r;
      ASSERT_EQ(whole->Occluded(shadow), brute) << "scale " << scale << " ray " << r;
    }
    EXPECT_GT(hits, 1500) << scale;
  }
}

// From ElementIntersector::kAnalyticGroupFrom analytic elements on, one
// Embree primitive is a group of neighbours. The hits must be those of one
// primitive per element: the exact minimum in (t, id), ties and coincident
// copies included, and the same any-hit answers, against the brute force
// and against a partition into slots too small to group.
TEST_F(IntersectorTest, GroupedAnalyticElementsHitAsOnePrimitiveEachDoes) {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-1, 1);
  auto rv = [&] { return Vec3(u(rng), u(rng), u(rng)); };
  std::vector<Element> els;
  const size_t n = ElementIntersector::kAnalyticGroupFrom + 1000;
  while (els.size() < n) {
    const Vec3 c = rv();
    if (els.size() % 10 == 9) {
      const Vec3 h = Vec3(0.004) + 0.01 * glm::abs(rv());
      els.push_back(BoxEl(c - h, c + h));
    } else {
      els.push_back(Sphere(c, 0.004 + 0.01 * std::abs(u(rng))));
    }
    if (els.size() % 50 == 0) els.push_back(els[rng() % els.size()]);  // a coincident copy
  }
  std::vector<ElementId> all(els.size());
  std::iota(all.begin(), all.end(), 0);
  auto whole = Build(els, all);
  std::vector<std::vector<ElementId>> parts(3);
  for (ElementId id : all) parts[rng() % 3].push_back(id);
  std::vector<std::unique_ptr<ElementIntersector>> slots;
  for (auto& p : parts) slots.push_back(Build(els, p));
  int hits = 0;
  for (int r = 0; r < 160; ++r) {
    const Vec3 o = 1.5 * rv();
    Vec3 d = glm::normalize(rv());
    if (r % 2 == 0) {  // at an element, near its edge as often as not
      const Box b = els[rng() % els.size()].Bounds();
      d = glm::normalize(b.Center() + 0.6 * (b.hi - b.lo) * rv() - o);
    }
    const RaySegment ray{o, d};
    const Hit brute_hit = BruteNearest(els, all, ray);
    const double bt = brute_hit.t;
    const ElementId best = brute_hit.element;
    const Hit one = whole->Nearest(ray);
    Hit chained;
    for (const auto& s : slots)
      if (Hit h = s->Nearest(ray, chained.t, chained.element); h.valid()) chained = h;
    ASSERT_EQ(one.element, best) << "ray " << r;
    ASSERT_EQ(chained.element, best) << "ray " << r;
    if (best != kNoElement) {
      ASSERT_EQ(one.t, bt) << "ray " << r;
      ++hits;
    }
    RaySegment shadow = ray;
    shadow.tmax = best != kNoElement ? bt : 4;
    ASSERT_EQ(whole->Occluded(shadow), BruteOccluded(els, all, shadow)) << "ray " << r;
  }
  EXPECT_GT(hits, 100);
}

TEST(Slabs, SubnormalDirectionComponentGivesNoNaN) {
  const Box b{Vec3(1, -1, -1), Vec3(2, 1, 1)};
  const Vec3 d(1, 4e-320, 0);  // a unit vector: the subnormal is below its rounding
  const SlabResult s = IntersectSlabs(b, Vec3(0, 0, 0), d, 0, kInfinity);
  EXPECT_TRUE(s.hit);
  EXPECT_EQ(s.t_enter, 1);
  EXPECT_EQ(s.t_exit, 2);
  const SlabResult edge =
      IntersectSlabs(b, Vec3(0, -1, 0), d, 0, kInfinity);  // on the lo face of y
  EXPECT_TRUE(edge.hit);
  EXPECT_FALSE(std::isnan(edge.t_enter) || std::isnan(edge.t_exit));
}

}  // namespace
}  // namespace treeray
