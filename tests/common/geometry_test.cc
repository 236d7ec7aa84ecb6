#include "common/geometry.h"

#include <gtest/gtest.h>

namespace treeray {
namespace {

TEST(Box, EmptyUntilExtended) {
  Box b;
  EXPECT_TRUE(b.Empty());
  b.Extend(Vec3(1, 2, 3));
  EXPECT_FALSE(b.Empty());
  EXPECT_EQ(b.lo, Vec3(1, 2, 3));
  EXPECT_EQ(b.hi, Vec3(1, 2, 3));
}

TEST(Slabs, RayAlongAxisWithZeroComponents) {
  Box b{Vec3(-1), Vec3(1)};
  auto r = IntersectSlabs(b, Vec3(0, 0, -5), Vec3(0, 0, 1), 0, kInfinity);
  ASSERT_TRUE(r.hit);
  EXPECT_DOUBLE_EQ(r.t_enter, 4);
  EXPECT_DOUBLE_EQ(r.t_exit, 6);
  EXPECT_EQ(r.enter_axis, 2);
  // Parallel and outside the x slab: never meets the box, no NaN.
  EXPECT_FALSE(IntersectSlabs(b, Vec3(2, 0, -5), Vec3(0, 0, 1), 0, kInfinity).hit);
  // On the slab's boundary plane counts as inside it.
  EXPECT_TRUE(IntersectSlabs(b, Vec3(1, 0, -5), Vec3(0, 0, 1), 0, kInfinity).hit);
}

TEST(Slabs, IntervalClipsTheHit) {
  Box b{Vec3(-1), Vec3(1)};
  EXPECT_FALSE(IntersectSlabs(b, Vec3(0, 0, -5), Vec3(0, 0, 1), 0, 3.9).hit);
  EXPECT_FALSE(IntersectSlabs(b, Vec3(0, 0, -5), Vec3(0, 0, 1), 6.1, 10).hit);
}

}  // namespace
}  // namespace treeray
