#include "common/primitives.h"

#include <gtest/gtest.h>

#include <cmath>

namespace treeray {
namespace {

TEST(IntersectSphere, HeadOnHitsNearSide) {
  auto t = IntersectSphere(Vec3(0, 0, -5), Vec3(0, 0, 1), Vec3(0), 1, 0, kInfinity);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 4);
}

TEST(IntersectSphere, FromInsideHitsFarSide) {
  auto t = IntersectSphere(Vec3(0), Vec3(1, 0, 0), Vec3(0), 2, 0, kInfinity);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 2);
}

TEST(IntersectSphere, GrazingTangentRay) {
  // Passes at distance exactly r: touches at one point (or misses by one
  // rounding), never a NaN.
  auto t = IntersectSphere(Vec3(-5, 1, 0), Vec3(1, 0, 0), Vec3(0), 1, 0, kInfinity);
  if (t) {
    EXPECT_NEAR(*t, 5, 1e-6);
  }
  EXPECT_FALSE(IntersectSphere(Vec3(-5, 1 + 1e-9, 0), Vec3(1, 0, 0), Vec3(0), 1, 0, kInfinity));
  auto in = IntersectSphere(Vec3(-5, 1 - 1e-6, 0), Vec3(1, 0, 0), Vec3(0), 1, 0, kInfinity);
  ASSERT_TRUE(in);
  EXPECT_NEAR(*in, 5 - std::sqrt(2e-6), 1e-6);
}

TEST(IntersectSphere, UnitSphereFarFromOriginKeepsPrecision) {
  // A unit sphere at 1e5, seen from 10 away: the same t as at the origin.
  const Vec3 c(1e5, 1e5, 1e5);
  auto t = IntersectSphere(c + Vec3(0, 0, -10), Vec3(0, 0, 1), c, 1, 0, kInfinity);
  ASSERT_TRUE(t);
  EXPECT_NEAR(*t, 9, 1e-9);
}

TEST(IntersectSphere, TinySphere) {
  const double r = 1e-4;
  auto t = IntersectSphere(Vec3(0, 0.5 * r, -1), Vec3(0, 0, 1), Vec3(0), r, 0, kInfinity);
  ASSERT_TRUE(t);
  EXPECT_NEAR(*t, 1 - r * std::sqrt(0.75), 1e-15);
}

TEST(IntersectSphere, RespectsInterval) {
  EXPECT_FALSE(IntersectSphere(Vec3(0, 0, -5), Vec3(0, 0, 1), Vec3(0), 1, 0, 3.5));
  auto t = IntersectSphere(Vec3(0, 0, -5), Vec3(0, 0, 1), Vec3(0), 1, 4.5, kInfinity);
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(*t, 6);
}

TEST(IntersectBox, AxisRayGivesFaceAxis) {
  auto h = IntersectBox(Vec3(0.5, 0.5, -3), Vec3(0, 0, 1), Vec3(0), Vec3(1), 0, kInfinity);
  ASSERT_TRUE(h);
  EXPECT_DOUBLE_EQ(h->t, 3);
  EXPECT_EQ(h->axis, 2);
}

TEST(IntersectBox, EdgeTieTakesLowestAxis) {
  // Diagonal through the edge x=0,y=0: the x and y slabs give the same t.
  auto h = IntersectBox(Vec3(-1, -1, 0.5), glm::normalize(Vec3(1, 1, 0)), Vec3(0), Vec3(1), 0,
                        kInfinity);
  ASSERT_TRUE(h);
  EXPECT_EQ(h->axis, 0);
}

TEST(IntersectBox, FlatBoxMicronThick) {
  const Vec3 lo(-1, 0, -1), hi(1, 1e-6, 1);
  auto top = IntersectBox(Vec3(0, 1, 0), Vec3(0, -1, 0), lo, hi, 0, kInfinity);
  ASSERT_TRUE(top);
  EXPECT_NEAR(top->t, 1 - 1e-6, 1e-15);
  EXPECT_EQ(top->axis, 1);
  // From just inside, the exit face is found, not the entry.
  auto exit = IntersectBox(Vec3(0, 0.5e-6, 0), Vec3(0, -1, 0), lo, hi, 0, kInfinity);
  ASSERT_TRUE(exit);
  EXPECT_NEAR(exit->t, 0.5e-6, 1e-18);
}

TEST(IntersectBox, GrazingRayAlongAFace) {
  // Lies in the plane y = 1 of the top face: touches, finite t, no NaN.
  auto h = IntersectBox(Vec3(-2, 1, 0.5), Vec3(1, 0, 0), Vec3(0), Vec3(1), 0, kInfinity);
  ASSERT_TRUE(h);
  EXPECT_DOUBLE_EQ(h->t, 2);
}

TEST(IntersectBox, MissesWhenParallelOutside) {
  EXPECT_FALSE(IntersectBox(Vec3(-2, 1.5, 0.5), Vec3(1, 0, 0), Vec3(0), Vec3(1), 0, kInfinity));
}

}  // namespace
}  // namespace treeray
