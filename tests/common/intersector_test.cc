#include "common/intersector.h"

#include <gtest/gtest.h>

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
  std::unique_ptr<ElementIntersector> Build(const std::vector<Element>& els,
                                            std::vector<ElementId> ids = {}) {
    if (ids.empty()) {
      ids.resize(els.size());
      std::iota(ids.begin(), ids.end(), 0);
    }
    auto dev = EmbreeDevice::Create();
    EXPECT_TRUE(dev.ok()) << dev.status();
    auto x = ElementIntersector::Build(*dev, els, ids);
    EXPECT_TRUE(x.ok()) << x.status();
    return std::move(x).value();
  }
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

}  // namespace
}  // namespace treeray
