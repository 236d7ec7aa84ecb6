// Image comparison and the exact double dump: what every golden and
// bit-identity test rests on.
#include "common/image.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tests/testing/test_support.h"

namespace treeray {
namespace {

// NaN and infinities are differences: a comparison that let them through
// would pass a broken render (std::max and `>` ignore NaN).
TEST(CompareImages, CountsNanAndInfinityAsDifferences) {
  Image a(2, 1), b(2, 1);
  a.pixels[0] = Vec3(0.5);
  b.pixels[0] = Vec3(0.5);
  auto same = CompareImages(a, b);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->max_abs, 0);
  EXPECT_EQ(same->non_finite, 0u);
  for (const double bad :
       {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
        -std::numeric_limits<double>::infinity()}) {
    Image c = b;
    c.pixels[1].y = bad;
    auto d = CompareImages(a, c);
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->non_finite, 1u) << bad;
    EXPECT_TRUE(std::isinf(d->max_abs)) << bad;
    EXPECT_TRUE(std::isinf(d->rmse)) << bad;
    EXPECT_EQ(d->differing_fraction, 0.5) << bad;
    auto both = CompareImages(c, c);  // NaN on both sides still differs
    ASSERT_TRUE(both.ok());
    EXPECT_EQ(both->non_finite, std::isnan(bad) ? 1u : 0u) << bad;
  }
}

// .f64 keeps every double; PFM rounds to float, so it cannot show a
// one-ulp change of a double.
TEST(ImageFiles, TheDoubleDumpKeepsEveryBit) {
  ::treeray::testing::ScratchDir dir;
  Image a(3, 2);
  for (size_t i = 0; i < a.pixels.size(); ++i)
    a.pixels[i] = Vec3(0.1 * i, 1.0 / 3 + i, std::nextafter(0.5, 1.0));
  ASSERT_TRUE(WriteImage(a, dir.path() + "/a.f64").ok());
  auto back = ReadImage(dir.path() + "/a.f64");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->width, 3);
  EXPECT_EQ(back->height, 2);
  EXPECT_EQ(back->pixels, a.pixels);
  ASSERT_TRUE(WriteImage(a, dir.path() + "/a.pfm").ok());
  auto pfm = ReadImage(dir.path() + "/a.pfm");
  ASSERT_TRUE(pfm.ok()) << pfm.status();
  EXPECT_NE(pfm->pixels, a.pixels);
}

}  // namespace
}  // namespace treeray
