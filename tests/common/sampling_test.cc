#include "common/sampling.h"

#include <gtest/gtest.h>

#include <set>

namespace treeray {
namespace {

TEST(Sampling, SingleSampleIsPixelCentre) {
  EXPECT_EQ(PixelSampleOffset(7, 123, 0, 1), glm::dvec2(0.5, 0.5));
}

TEST(Sampling, SquareCountIsJitteredGrid) {
  for (uint32_t k : {2u, 4u, 8u}) {
    std::set<std::pair<int, int>> cells;
    for (uint32_t s = 0; s < k * k; ++s) {
      glm::dvec2 p = StratifiedSample(s, k * k, 99);
      ASSERT_GE(p.x, 0);
      ASSERT_LT(p.x, 1);
      ASSERT_GE(p.y, 0);
      ASSERT_LT(p.y, 1);
      cells.insert({static_cast<int>(p.x * k), static_cast<int>(p.y * k)});
    }
    EXPECT_EQ(cells.size(), k * k) << "one point per cell of the " << k << "x" << k << " grid";
  }
}

TEST(Sampling, NonSquareCountStaysInsideUnitSquare) {
  for (uint32_t n : {2u, 3u, 5u, 7u, 10u}) {
    for (uint32_t s = 0; s < n; ++s) {
      glm::dvec2 p = StratifiedSample(s, n, 5);
      EXPECT_GE(p.x, 0);
      EXPECT_LT(p.x, 1);
      EXPECT_GE(p.y, 0);
      EXPECT_LT(p.y, 1);
    }
  }
}

TEST(Sampling, DependsOnlyOnItsKey) {
  EXPECT_EQ(PixelSampleOffset(1, 2, 3, 16), PixelSampleOffset(1, 2, 3, 16));
  EXPECT_NE(PixelSampleOffset(1, 2, 3, 16), PixelSampleOffset(2, 2, 3, 16));
  EXPECT_NE(PixelSampleOffset(1, 2, 3, 16), PixelSampleOffset(1, 3, 3, 16));
}

}  // namespace
}  // namespace treeray
