#include "coordinator/work_balance.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "cli/tree_report.h"
#include "common/interval_tree.h"
#include "common/scene_loader.h"
#include "coordinator/coordinator.h"
#include "coordinator/embedded_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

constexpr Slot kSlots = 7;

// A scene of uniform boxes whose busy part (x < 20) costs 30 times as much
// per element as the rest, and a slot's CPU: what it spends whatever it
// holds, plus its elements' cost; hits follow the cost.
struct Synthetic {
  std::vector<Box> boxes;
  std::shared_ptr<BoxSample> sample = std::make_shared<BoxSample>();
  uint64_t capacity = 0;

  Synthetic() {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0, 100);
    for (ElementId id = 0; id < 5000; ++id) {
      const Vec3 c(u(rng), u(rng), u(rng));
      boxes.push_back(PaddedBox(Box{c, c + Vec3(0.5)}));
      sample->Add(id, boxes.back());
    }
    capacity = IntervalTree::DefaultCapacity(boxes.size(), kSlots);
  }
  static double Cost(const Box& b) { return b.lo.x < 20 ? 30e-6 : 1e-6; }
  FrameStats Frame(const PlacementPlan& plan) const {
    FrameStats s;
    s.per_slot.resize(kSlots);
    for (SlotCounters& c : s.per_slot) c.slot_cpu_seconds = 2e-3;
    for (const Box& b : boxes) {
      SlotCounters& c = s.per_slot[plan.SlotOf(b) - 1];
      c.slot_cpu_seconds += Cost(b);
      c.trace.hits += static_cast<uint64_t>(Cost(b) * 1e6);
    }
    return s;
  }
};

TEST(WorkBalance, WhatASlotSpendsWithoutElementsIsTheFitsIntercept) {
  FrameStats s;
  s.per_slot.resize(5);
  for (int k = 0; k < 5; ++k) {
    s.per_slot[k].trace.hits = 1000 * (k + 1);
    s.per_slot[k].slot_cpu_seconds = 0.01 + 2e-6 * s.per_slot[k].trace.hits;
  }
  EXPECT_NEAR(WorkBalance::ElementFreeCpu(s), 0.01, 1e-9);
  // CPU that falls as hits grow says nothing of the kind.
  for (int k = 0; k < 5; ++k) s.per_slot[k].slot_cpu_seconds = 0.1 - 1e-5 * k;
  EXPECT_EQ(WorkBalance::ElementFreeCpu(s), 0);
}

// A slot busier than the mean issues fewer primaries next frame, one
// idler more; the shares add up to 1, and a frame whose CPU does not grow
// with its hits tells nothing.
TEST(WorkBalance, BusierSlotsAreDealtFewerPrimaries) {
  FrameStats s;
  s.per_slot.resize(4);
  const uint64_t hits[] = {1000, 2000, 3000, 6000};
  for (int k = 0; k < 4; ++k) {
    s.per_slot[k].trace.hits = hits[k];
    s.per_slot[k].slot_cpu_seconds = 0.01 + 2e-6 * hits[k];
  }
  const std::vector<double> shares = WorkBalance::IssueShares(s, {});
  ASSERT_EQ(shares.size(), 4u);
  double sum = 0;
  for (double x : shares) sum += x;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_LT(shares[3], 0.25);  // the busiest
  EXPECT_GT(shares[0], 0.25);  // the idlest
  EXPECT_LT(shares[3], shares[2]);
  for (SlotCounters& c : s.per_slot) c.slot_cpu_seconds = 0.05;
  EXPECT_TRUE(WorkBalance::IssueShares(s, {}).empty());
}

TEST(WorkBalance, FramesMoveTheBoundariesUntilTheWorkIsSpread) {
  const Synthetic scene;
  WorkBalance balance;
  PlacementPlan plan = PlacementPlan::FromSample(*scene.sample, kSlots, scene.capacity);
  const double first = ModelledSpeedup(scene.Frame(plan));
  EXPECT_LT(first, 4.0);  // the busy part's slots carry the frame
  uint64_t revision = 1;
  double last = first;
  for (int round = 0; round < 8; ++round) {
    balance.Placed(scene.sample, plan, Vec3(50, 50, -100), 1, revision);
    const FrameStats frame = scene.Frame(plan);
    last = ModelledSpeedup(frame);
    std::optional<WorkBalance::Proposal> p = balance.AfterFrame(frame, 1, revision, scene.capacity);
    if (!p) break;
    plan = p->plan;
    ++revision;
    // However the work lies, no slot holds more than its share allows.
    std::vector<uint64_t> counts(kSlots + 1, 0);
    for (const Box& b : scene.boxes) ++counts[plan.SlotOf(b)];
    const double even = static_cast<double>(scene.boxes.size()) / kSlots;
    for (Slot k = 1; k <= kSlots; ++k)
      EXPECT_LE(counts[k], 1.1 * WorkBalance::kMaxShareFactor * even) << "slot " << k;
  }
  EXPECT_GT(last, 5.5) << "from " << first;
}

TEST(WorkBalance, AFrameOfAnotherPlacementProposesNothing) {
  const Synthetic scene;
  WorkBalance balance;
  const PlacementPlan plan = PlacementPlan::FromSample(*scene.sample, kSlots, scene.capacity);
  balance.Placed(scene.sample, plan, Vec3(50, 50, -100), 1, 7);
  const FrameStats frame = scene.Frame(plan);
  EXPECT_FALSE(balance.AfterFrame(frame, 1, 8, scene.capacity));  // an edit since
  EXPECT_FALSE(balance.AfterFrame(frame, 2, 7, scene.capacity));  // another scene
  EXPECT_TRUE(balance.AfterFrame(frame, 1, 7, scene.capacity));
}

// A plan that measures clearly worse than the best so far sends the scene
// back to the best, and balancing stops.
TEST(WorkBalance, AWorsePlanGoesBackToTheBestAndStops) {
  const Synthetic scene;
  WorkBalance balance;
  const PlacementPlan counts = PlacementPlan::FromSample(*scene.sample, kSlots, scene.capacity);
  balance.Placed(scene.sample, counts, Vec3(50, 50, -100), 1, 1);
  FrameStats good = scene.Frame(counts);
  std::optional<WorkBalance::Proposal> p = balance.AfterFrame(good, 1, 1, scene.capacity);
  ASSERT_TRUE(p);
  balance.Placed(scene.sample, p->plan, Vec3(50, 50, -100), 1, 2);
  FrameStats bad = good;  // the next plan's frame, made to measure far worse
  bad.per_slot[0].slot_cpu_seconds *= 10;
  p = balance.AfterFrame(bad, 1, 2, scene.capacity);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->speedup_new, ModelledSpeedup(good));
  for (Slot k = 1; k <= kSlots; ++k) {
    EXPECT_EQ(p->plan.split(k).left_below, counts.split(k).left_below) << "slot " << k;
    EXPECT_EQ(p->plan.split(k).right_above, counts.split(k).right_above) << "slot " << k;
  }
  balance.Placed(scene.sample, p->plan, Vec3(50, 50, -100), 1, 3);
  EXPECT_FALSE(balance.AfterFrame(good, 1, 3, scene.capacity));
}

// The whole loop on a real cluster: probe frames place the scene again by
// their per-slot CPU; the tree still holds every element once, its copies
// equal their sources, and the frame after it is the one-slot frame bit
// for bit. Rays cross slots here (ancestors' copies only).
TEST(WorkBalance, PlacementsByWorkLeaveTheTreeAndTheImageAsTheyWere) {
  auto load = [] {
    auto scene = LoadSceneFile(::treeray::testing::ScenePath("spheres.json"));
    if (scene.ok()) {
      scene->image.width = 64;
      scene->image.height = 48;
      scene->render.spp = 2;
    }
    return scene;
  };
  auto one = load();
  ASSERT_TRUE(one.ok()) << one.status();
  RenderOptions single;
  single.threads = 2;
  auto reference = RenderFrame(*std::move(one), single);
  ASSERT_TRUE(reference.ok()) << reference.status();

  RenderOptions o;
  o.nodes = 7;
  o.threads = 2;
  o.whole_copy_bytes = 0;
  o.balance_min_gain = 0;  // each probe places again (unless one measured worse)
  auto cluster = EmbeddedCluster::Start(o);
  ASSERT_TRUE(cluster.ok()) << cluster.status();
  Coordinator& c = (*cluster)->coordinator();
  auto scene = load();
  ASSERT_TRUE(scene.ok()) << scene.status();
  c.LoadScene(*std::move(scene), std::nullopt);
  int placed = 0;
  for (int round = 0; round < 3; ++round) {
    FrameRequest probe;
    probe.spp = 1;
    probe.balance_work = true;
    auto frame = (*cluster)->Render(probe);
    ASSERT_TRUE(frame.ok()) << frame.status();
    placed += frame->placed_by_work;
  }
  EXPECT_GE(placed, 1);
  auto slots = c.InspectSlots();
  ASSERT_TRUE(slots.ok()) << slots.status();
  EXPECT_TRUE(CheckTreeInvariants(*slots, c.element_count(), c.CopiesRevision()).ok());
  auto frame = (*cluster)->Render();
  ASSERT_TRUE(frame.ok()) << frame.status();
  ASSERT_EQ(frame->image.pixels.size(), reference->image.pixels.size());
  EXPECT_TRUE(frame->image.pixels == reference->image.pixels)
      << "a placement by work changed the image";
}

}  // namespace
}  // namespace treeray
