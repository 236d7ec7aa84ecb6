#include "common/interval_rules.h"

#include <gtest/gtest.h>

namespace treeray {
namespace {

TEST(IntervalRules, TheThreeAssertions) {
  const Interval c{2, 6}, l{0, 4}, r{5, 9};
  EXPECT_TRUE(RulesHold(c, l, r));
  // L.hi < R.lo: left and right must not overlap (touching is overlap).
  EXPECT_NE(RuleViolation(c, {0, 5}, r).find("L.hi < R.lo"), std::string::npos);
  // C.lo < R.lo: centre may not start at or right of R.
  EXPECT_NE(RuleViolation({5, 8}, l, r).find("C.lo < R.lo"), std::string::npos);
  // C.hi > L.hi: centre may not end at or left of L's end.
  EXPECT_NE(RuleViolation({1, 4}, l, r).find("C.hi > L.hi"), std::string::npos);
}

TEST(IntervalRules, ApplyOnlyWhereSetsAreNonEmpty) {
  const Interval none;
  EXPECT_TRUE(RulesHold(none, {0, 4}, {5, 9}));
  EXPECT_TRUE(RulesHold({7, 8}, none, {5, 9}) == false);  // C.lo >= R.lo still applies
  EXPECT_TRUE(RulesHold({1, 2}, {0, 4}, none) == false);  // C.hi <= L.hi still applies
  EXPECT_TRUE(RulesHold({1, 2}, none, none));
  EXPECT_TRUE(RulesHold(none, none, none));
  EXPECT_TRUE(RulesHold(none, {0, 9}, none));
}

TEST(IntervalRules, PaddingMakesTrueIntervalsAtEveryScale) {
  for (double x : {0.0, 1e-300, 1e-4, 1.0, 1e5, -1e5, 1e300}) {
    Box b{Vec3(x), Vec3(x)};
    Box p = PaddedBox(b);
    for (int a = 0; a < 3; ++a) {
      EXPECT_LT(p.lo[a], p.hi[a]) << x;
      EXPECT_LE(p.lo[a], x);
      EXPECT_GE(p.hi[a], x);
      EXPECT_LE(p.hi[a] - p.lo[a], 2 * std::max(std::abs(x), 1e-290) * 0x1p-39) << x;
    }
  }
  // Non-flat extents are left alone.
  Box b{Vec3(0, 1, 2), Vec3(1, 1, 3)};
  Box p = PaddedBox(b);
  EXPECT_EQ(p.lo.x, 0);
  EXPECT_EQ(p.hi.x, 1);
  EXPECT_LT(p.lo.y, 1);
  EXPECT_GT(p.hi.y, 1);
}

}  // namespace
}  // namespace treeray
