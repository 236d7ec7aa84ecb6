#include "common/placement_plan.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "common/interval_tree.h"

namespace treeray {
namespace {

std::vector<Box> UniformBoxes(size_t n, uint32_t seed, double size = 2.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Box> out;
  for (size_t i = 0; i < n; ++i) {
    const Vec3 c(u(rng) * 100, u(rng) * 100, u(rng) * 100);
    out.push_back(PaddedBox(Box{c, c + Vec3(u(rng), u(rng), u(rng)) * size}));
  }
  return out;
}

// Each element routed from the root by the plan: the slot it ends in.
std::vector<uint64_t> Route(const PlacementPlan& plan, const std::vector<Box>& boxes) {
  const Slot n = plan.slot_count();
  std::vector<uint64_t> per_slot(n + 1, 0);
  for (const Box& b : boxes) {
    Slot k = kRootSlot;
    while (LeftSlot(k) <= n) {
      const int side = SplitSide(plan.split(k), AxisInterval(b, DividingAxis(k)));
      if (side < 0) break;
      k = side == kLeftSide ? LeftSlot(k) : RightSlot(k);
    }
    ++per_slot[k];
  }
  return per_slot;
}

TEST(PlacementPlan, AnySplitWithLeftNotAboveRightKeepsTheRules) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-10, 10);
  for (int trial = 0; trial < 500; ++trial) {
    const std::vector<Box> boxes = UniformBoxes(200, trial, 1 + trial % 7);
    double a = u(rng) * 10 + 50, b = u(rng) * 10 + 50;
    if (a > b) std::swap(a, b);
    if (trial % 5 == 0) b = a;  // one boundary
    const SlotSplit s{a, b};
    ASSERT_TRUE(CheckSplit(s).ok());
    Interval c, side[2];
    for (const Box& box : boxes) {
      const Interval e = AxisInterval(box, 0);
      const int to = SplitSide(s, e);
      (to < 0 ? c : side[to]).Extend(e);
    }
    ASSERT_TRUE(RulesHold(c, side[0], side[1]))
        << RuleViolation(c, side[0], side[1]) << " split " << a << " " << b;
  }
}

TEST(PlacementPlan, ASplitWhoseBoundariesCrossIsRefused) {
  EXPECT_FALSE(CheckSplit({2.0, 1.0}).ok());
  EXPECT_FALSE(CheckSplit({std::nan(""), 1.0}).ok());
  EXPECT_FALSE(CheckSplit({0.0, std::nan("")}).ok());
  EXPECT_TRUE(CheckSplit({-kInfinity, kInfinity}).ok());
  EXPECT_TRUE(CheckSplit({1.0, 1.0}).ok());
}

TEST(PlacementPlan, TheSampleDoesNotDependOnOrder) {
  const std::vector<Box> boxes = UniformBoxes(5000, 9);
  BoxSample forward(300), backward(300);
  for (ElementId i = 0; i < boxes.size(); ++i) forward.Add(i, boxes[i]);
  for (ElementId i = boxes.size(); i-- > 0;) backward.Add(i, boxes[i]);
  EXPECT_EQ(forward.offered(), 5000u);
  ASSERT_EQ(forward.size(), 300u);
  auto key = [](const Box& b) { return std::make_tuple(b.lo.x, b.lo.y, b.lo.z); };
  std::vector<Box> f = forward.Boxes(), r = backward.Boxes();
  auto by_key = [&](const Box& x, const Box& y) { return key(x) < key(y); };
  std::sort(f.begin(), f.end(), by_key);
  std::sort(r.begin(), r.end(), by_key);
  for (size_t i = 0; i < f.size(); ++i) EXPECT_EQ(key(f[i]), key(r[i])) << i;
}

TEST(PlacementPlan, AWholeSampleForeseesEveryShareExactly) {
  const std::vector<Box> boxes = UniformBoxes(3000, 3);
  BoxSample sample;
  for (ElementId i = 0; i < boxes.size(); ++i) sample.Add(i, boxes[i]);
  for (Slot n : {2u, 3u, 7u, 15u, 31u}) {
    const PlacementPlan plan =
        PlacementPlan::FromSample(sample, n, IntervalTree::DefaultCapacity(boxes.size(), n));
    const std::vector<uint64_t> got = Route(plan, boxes);
    for (Slot k = 1; k <= n; ++k)
      EXPECT_EQ(got[k], plan.expected_share(k)) << "N=" << n << " " << k;
  }
}

// A sample of a few thousand out of 200k places within the balance the
// cluster promises (max/mean <= 1.25 at N = 15), and foresees each share
// to a few percent.
TEST(PlacementPlan, ASmallSampleBalancesALargeScene) {
  const std::vector<Box> boxes = UniformBoxes(200000, 11, 0.5);
  BoxSample sample(8192);
  for (ElementId i = 0; i < boxes.size(); ++i) sample.Add(i, boxes[i]);
  for (Slot n : {7u, 15u}) {
    const PlacementPlan plan =
        PlacementPlan::FromSample(sample, n, IntervalTree::DefaultCapacity(boxes.size(), n));
    const std::vector<uint64_t> got = Route(plan, boxes);
    const uint64_t max = *std::max_element(got.begin() + 1, got.end());
    EXPECT_LE(static_cast<double>(max) / (static_cast<double>(boxes.size()) / n), 1.25) << n;
    for (Slot k = 1; k <= n; ++k)
      EXPECT_NEAR(static_cast<double>(got[k]), static_cast<double>(plan.expected_share(k)),
                  0.1 * plan.expected_share(k))
          << "N=" << n << " slot " << k;
  }
}

// Elements that all straddle one place (long thin boxes across the
// root's axis) stay at the root; what can go down does, evenly.
TEST(PlacementPlan, StraddlersStayAndTheRestSplitsEvenly) {
  std::vector<Box> boxes = UniformBoxes(2000, 4);
  for (int i = 0; i < 1000; ++i) boxes.push_back(PaddedBox(Box{Vec3(-1, i, 0), Vec3(101, i, 1)}));
  BoxSample sample;
  for (ElementId i = 0; i < boxes.size(); ++i) sample.Add(i, boxes[i]);
  const PlacementPlan plan = PlacementPlan::FromSample(sample, 3, 1000);
  const std::vector<uint64_t> got = Route(plan, boxes);
  EXPECT_GE(got[1], 1000u);
  EXPECT_NEAR(static_cast<double>(got[2]), static_cast<double>(got[3]), 0.1 * got[2]);
}

TEST(PlacementPlan, UnitMassesAreThePlainCounts) {
  const std::vector<Box> boxes = UniformBoxes(3000, 11);
  BoxSample sample;
  for (size_t i = 0; i < boxes.size(); ++i) sample.Add(static_cast<ElementId>(i), boxes[i]);
  for (Slot n : {2u, 7u, 15u}) {
    const uint64_t capacity = IntervalTree::DefaultCapacity(boxes.size(), n);
    const PlacementPlan counts = PlacementPlan::FromSample(sample, n, capacity);
    const PlacementPlan ones =
        PlacementPlan::FromSample(sample, n, capacity, std::vector<uint32_t>(sample.size(), 1));
    for (Slot k = 1; k <= n; ++k) {
      EXPECT_EQ(counts.split(k).left_below, ones.split(k).left_below) << "slot " << k;
      EXPECT_EQ(counts.split(k).right_above, ones.split(k).right_above) << "slot " << k;
      EXPECT_EQ(counts.expected_share(k), ones.expected_share(k)) << "slot " << k;
    }
  }
}

TEST(PlacementPlan, SlotOfIsWhereTheSplitsSendABox) {
  const std::vector<Box> boxes = UniformBoxes(2000, 12, 6.0);
  BoxSample sample;
  for (size_t i = 0; i < boxes.size(); ++i) sample.Add(static_cast<ElementId>(i), boxes[i]);
  const PlacementPlan plan =
      PlacementPlan::FromSample(sample, 15, IntervalTree::DefaultCapacity(boxes.size(), 15));
  std::vector<uint64_t> by_slot_of(16, 0);
  for (const Box& b : boxes) ++by_slot_of[plan.SlotOf(b)];
  EXPECT_EQ(by_slot_of, Route(plan, boxes));
}

// Boxes in one corner weigh 20 times the rest: their slots get fewer of
// them, so that the mass, not the count, comes out even, and every split
// still keeps the interval rules.
TEST(PlacementPlan, MassesEvenTheMassNotTheCount) {
  const std::vector<Box> boxes = UniformBoxes(6000, 13);
  BoxSample sample;
  for (size_t i = 0; i < boxes.size(); ++i) sample.Add(static_cast<ElementId>(i), boxes[i]);
  const std::vector<Box> sampled = sample.Boxes();
  std::vector<uint32_t> masses(sampled.size());
  for (size_t i = 0; i < sampled.size(); ++i) masses[i] = sampled[i].lo.x < 30 ? 20 : 1;
  const Slot n = 7;
  const uint64_t capacity = IntervalTree::DefaultCapacity(boxes.size(), n);
  auto spread = [&](const PlacementPlan& plan, bool by_mass) {
    std::vector<double> per_slot(n + 1, 0);
    for (size_t i = 0; i < sampled.size(); ++i)
      per_slot[plan.SlotOf(sampled[i])] += by_mass ? masses[i] : 1;
    const double max = *std::max_element(per_slot.begin() + 1, per_slot.end());
    double sum = 0;
    for (Slot k = 1; k <= n; ++k) sum += per_slot[k];
    return max / (sum / n);  // busiest over the mean
  };
  const PlacementPlan counts = PlacementPlan::FromSample(sample, n, capacity);
  const PlacementPlan weighed = PlacementPlan::FromSample(sample, n, capacity, masses);
  for (Slot k = 1; k <= n; ++k) EXPECT_TRUE(CheckSplit(weighed.split(k)).ok()) << "slot " << k;
  EXPECT_GT(spread(counts, true), 1.8);    // the corner's slots carry most of the mass
  EXPECT_LT(spread(weighed, true), 1.3);   // now the mass is even
  EXPECT_GT(spread(weighed, false), 1.5);  // and the counts are not
}

}  // namespace
}  // namespace treeray
