#include "common/interval_tree.h"

#include <gtest/gtest.h>

#include <random>

#include "absl/container/flat_hash_map.h"

namespace treeray {
namespace {

TreeElement El(ElementId id, Vec3 lo, Vec3 hi) { return {id, PaddedBox(Box{lo, hi})}; }

// Scene shapes the property tests draw from, seeded and repeatable.
enum class Shape { kUniform, kClustered, kSameBox, kHugePlusUniform, kFlat, kFar, kTiny };
const char* ShapeName(Shape s) {
  switch (s) {
    case Shape::kUniform:
      return "uniform";
    case Shape::kClustered:
      return "clustered";
    case Shape::kSameBox:
      return "samebox";
    case Shape::kHugePlusUniform:
      return "huge";
    case Shape::kFlat:
      return "flat";
    case Shape::kFar:
      return "far1e5";
    case Shape::kTiny:
      return "tiny1e-4";
  }
  return "?";
}

class Generator {
 public:
  Generator(Shape shape, uint32_t seed) : shape_(shape), rng_(seed) {}
  Box Next(ElementId id) {
    std::uniform_real_distribution<double> u(0, 1);
    auto uv = [&] { return Vec3(u(rng_), u(rng_), u(rng_)); };
    switch (shape_) {
      case Shape::kUniform: {
        const Vec3 c = uv() * 100.0;
        return {c, c + uv() * 2.0 + Vec3(0.01)};
      }
      case Shape::kClustered: {
        const Vec3 centre = Vec3((id % 3) * 40.0, ((id / 3) % 2) * 40.0, 0);
        std::normal_distribution<double> g(0, 1.5);
        const Vec3 c = centre + Vec3(g(rng_), g(rng_), g(rng_));
        return {c, c + uv() * 0.5 + Vec3(0.01)};
      }
      case Shape::kSameBox:
        return {Vec3(1, 2, 3), Vec3(2, 3, 4)};
      case Shape::kHugePlusUniform: {
        if (id % 97 == 0) return {Vec3(-1000), Vec3(1000)};
        const Vec3 c = uv() * 100.0;
        return {c, c + Vec3(1)};
      }
      case Shape::kFlat: {
        const Vec3 c = uv() * 100.0;
        Vec3 hi = c + uv() * 3.0;
        hi[id % 3] = c[id % 3];  // zero extent on one axis
        return {c, hi};
      }
      case Shape::kFar: {
        const Vec3 c = Vec3(1e5) + uv() * 10.0;
        return {c, c + uv() * 0.1 + Vec3(1e-3)};
      }
      case Shape::kTiny: {
        const Vec3 c = uv() * 1e-4;
        return {c, c + uv() * 1e-6 + Vec3(1e-8)};
      }
    }
    return {};
  }

 private:
  Shape shape_;
  std::mt19937 rng_;
};

TEST(IntervalTree, SingleSlotKeepsEverything) {
  IntervalTree t(1, 2);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 10; ++i) els.push_back(El(i, Vec3(i), Vec3(i + 1)));
  t.InsertAll(els);
  EXPECT_EQ(t.slot(1).size(), 10u);
  EXPECT_TRUE(t.CheckInvariants().ok());
  EXPECT_EQ(t.Balance().over_capacity, 8u);
}

TEST(IntervalTree, BalancingSplitsLeftAndRight) {
  // Ten unit boxes along x, capacity 4, three slots: the root keeps the
  // middle, the left child the least-hi ones, the right the greatest-lo.
  IntervalTree t(3, 4);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 10; ++i) els.push_back(El(i, Vec3(i, 0, 0), Vec3(i + 0.9, 1, 1)));
  t.InsertAll(els);
  ASSERT_TRUE(t.CheckInvariants().ok()) << t.CheckInvariants();
  EXPECT_EQ(t.slot(1).size(), 4u);
  EXPECT_EQ(t.slot(2).size(), 3u);
  EXPECT_EQ(t.slot(3).size(), 3u);
  EXPECT_NE(t.slot(2).BoxOf(0), nullptr);
  EXPECT_NE(t.slot(3).BoxOf(9), nullptr);
  EXPECT_LT(t.slot(1).ChildInterval(kLeftSide).hi, t.slot(1).ChildInterval(kRightSide).lo);
}

TEST(SlotState, ASummaryAnswersTheRulesAsTheElementsDidAndRefillsToThem) {
  // Slot 1 of 3 on x, with children either side: the summary (hull and
  // count, what a placed slot keeps) must give the same C, C box, count,
  // "may hold" answers and rule check as the elements it stands for.
  SlotState full(1, 3), summary(1, 3);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 6; ++i)
    els.push_back(El(i, Vec3(2 + i * 0.5, -i, 0), Vec3(3 + i * 0.5, 1, 2 + i)));
  full.AcceptBatch(els);
  summary.AcceptBatch(els);
  for (SlotState* s : {&full, &summary}) {
    s->SetChildSummary(kLeftSide, PaddedBox(Box{Vec3(0), Vec3(1)}), 4);
    s->SetChildSummary(kRightSide, PaddedBox(Box{Vec3(9, 0, 0), Vec3(10, 1, 1)}), 4);
  }
  summary.KeepSummaryOnly();
  ASSERT_TRUE(summary.summary_only());
  EXPECT_TRUE(summary.elements().empty()) << "the per-element state is let go of";
  EXPECT_EQ(summary.size(), full.size());
  EXPECT_EQ(summary.C().lo, full.C().lo);
  EXPECT_EQ(summary.C().hi, full.C().hi);
  EXPECT_EQ(summary.CBox().lo, full.CBox().lo);
  EXPECT_EQ(summary.CBox().hi, full.CBox().hi);
  EXPECT_EQ(summary.SubtreeCount(), full.SubtreeCount());
  EXPECT_EQ(summary.Violation(), full.Violation());
  for (const Box& b :
       {PaddedBox(Box{Vec3(2.5), Vec3(3)}), PaddedBox(Box{Vec3(0.2), Vec3(0.8)}),
        PaddedBox(Box{Vec3(9.5, 0, 0), Vec3(9.6, 1, 1)}), PaddedBox(Box{Vec3(-5), Vec3(20)})}) {
    const SlotState::Where a = summary.MayHold(b), e = full.MayHold(b);
    EXPECT_EQ(a.centre, e.centre);
    EXPECT_EQ(a.left, e.left);
    EXPECT_EQ(a.right, e.right);
  }
  // A C area shrunk past a child's interval is a violation the summary
  // reports as the elements would.
  SlotState tight(1, 3);
  tight.Accept(El(0, Vec3(0.5), Vec3(0.6)));
  tight.SetChildSummary(kLeftSide, PaddedBox(Box{Vec3(0), Vec3(1)}), 1);
  const std::string broken = tight.Violation();
  ASSERT_FALSE(broken.empty());
  tight.KeepSummaryOnly();
  EXPECT_EQ(tight.Violation(), broken);

  summary.Refill(els);
  EXPECT_FALSE(summary.summary_only());
  EXPECT_EQ(summary.elements().size(), els.size());
  EXPECT_EQ(summary.C().lo, full.C().lo);
  EXPECT_EQ(summary.CBox().hi, full.CBox().hi);
  const auto m = summary.ChooseMove(2), f = full.ChooseMove(2);
  ASSERT_EQ(m.has_value(), f.has_value());
  if (m) {
    EXPECT_EQ(m->id, f->id);
    EXPECT_EQ(m->side, f->side);
  }
}

TEST(IntervalTree, AMoveThatBreaksARuleDoesNotHappen) {
  // All elements share one box: no move can keep C.hi > L.hi strictly, so
  // everything stays at the root, however full.
  IntervalTree t(7, 1);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 20; ++i) els.push_back(El(i, Vec3(0), Vec3(1)));
  t.InsertAll(els);
  EXPECT_TRUE(t.CheckInvariants().ok());
  // The first can go down (its side is empty), the next cannot.
  EXPECT_GE(t.slot(1).size(), 18u);
}

TEST(IntervalTree, RulesApplyInTheDividingAxisOnly) {
  // Elements that overlap completely in y and z but are apart in x: the
  // root (axis x) splits them, and the children's boxes may overlap each
  // other and the root's C box in y and z as much as they like.
  IntervalTree t(3, 2);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 6; ++i)
    els.push_back(El(i, Vec3(i * 2.0, -5, -5), Vec3(i * 2.0 + 1, 5, 5)));
  t.InsertAll(els);
  ASSERT_TRUE(t.CheckInvariants().ok()) << t.CheckInvariants();
  EXPECT_GT(t.slot(2).size(), 0u);
  EXPECT_GT(t.slot(3).size(), 0u);
  const Box l = t.slot(1).ChildBox(kLeftSide), r = t.slot(1).ChildBox(kRightSide);
  EXPECT_EQ(l.lo.y, r.lo.y);  // identical in y and z
  EXPECT_EQ(l.hi.z, r.hi.z);
  EXPECT_LT(l.hi.x, r.lo.x);  // apart in x, the root's axis
  // The same elements stacked in y instead cannot be split at the root:
  // their x extents are identical, so C.hi > L.hi can never hold.
  IntervalTree u(3, 2);
  std::vector<TreeElement> stacked;
  for (ElementId i = 0; i < 6; ++i)
    stacked.push_back(El(i, Vec3(-5, i * 2.0, -5), Vec3(5, i * 2.0 + 1, 5)));
  u.InsertAll(stacked);
  ASSERT_TRUE(u.CheckInvariants().ok());
  EXPECT_GE(u.slot(1).size(), 5u);
}

TEST(IntervalTree, OnlyLeftChildWhenSlotCountIsEven) {
  IntervalTree t(2, 3);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 10; ++i) els.push_back(El(i, Vec3(i, 0, 0), Vec3(i + 0.5, 1, 1)));
  t.InsertAll(els);
  EXPECT_TRUE(t.CheckInvariants().ok());
  EXPECT_EQ(t.slot(1).size() + t.slot(2).size(), 10u);
  EXPECT_GT(t.slot(2).size(), 0u);
}

TEST(IntervalTree, LocateWalksTheRules) {
  IntervalTree t(15, 10);
  std::vector<TreeElement> els;
  Generator g(Shape::kUniform, 1);
  for (ElementId i = 0; i < 500; ++i) els.push_back({i, PaddedBox(g.Next(i))});
  t.InsertAll(els);
  ASSERT_TRUE(t.CheckInvariants().ok());
  int visited_total = 0;
  for (const TreeElement& e : els) {
    int visited = 0;
    auto k = t.Locate(e.id, e.box, &visited);
    ASSERT_TRUE(k.has_value()) << e.id;
    EXPECT_NE(t.slot(*k).BoxOf(e.id), nullptr);
    visited_total += visited;
  }
  EXPECT_LT(visited_total, 500 * 15);  // the rules prune paths
  EXPECT_FALSE(t.Locate(9999, els[0].box).has_value());
}

TEST(IntervalTree, EditsKeepRulesAndRejectBadIds) {
  IntervalTree t(7, 3);
  std::vector<TreeElement> els;
  for (ElementId i = 0; i < 30; ++i)
    els.push_back(El(i, Vec3(i, i % 5, 0), Vec3(i + 0.5, i % 5 + 1, 1)));
  t.InsertAll(els);
  EXPECT_EQ(t.Insert(els[3]).code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(t.Remove(77, els[0].box).code(), absl::StatusCode::kNotFound);
  ASSERT_TRUE(t.Remove(els[10].id, els[10].box).ok());
  ASSERT_TRUE(t.CheckInvariants().ok()) << t.CheckInvariants();
  const Box moved = PaddedBox(Box{Vec3(-50, 0, 0), Vec3(-49, 1, 1)});
  ASSERT_TRUE(t.Move(els[15].id, els[15].box, moved).ok());
  ASSERT_TRUE(t.CheckInvariants().ok()) << t.CheckInvariants();
  EXPECT_TRUE(t.Locate(els[15].id, moved).has_value());
}

TEST(IntervalTree, PrivateAreaAndAncestorQuery) {
  // A huge element stays at the root and covers everything: no subtree has
  // a private area, and every segment must check the root.
  IntervalTree t(7, 2);
  std::vector<TreeElement> els = {El(0, Vec3(-100), Vec3(100))};
  for (ElementId i = 1; i < 20; ++i) els.push_back(El(i, Vec3(i * 3.0), Vec3(i * 3.0 + 1)));
  t.InsertAll(els);
  ASSERT_TRUE(t.CheckInvariants().ok());
  for (Slot k = 2; k <= 7; ++k) {
    if (t.slot(k).SubtreeCount() == 0) continue;
    EXPECT_NEAR(t.PrivateShare(k), 0.0, 1e-12) << k;
    const Box b = t.slot(k).SubtreeBox();
    EXPECT_TRUE(t.SegmentNeedsAncestors(k, b.lo, b.hi));
  }
  EXPECT_EQ(t.PrivateShare(1), 1.0);
  // Without it, the leaves' boxes mostly lie outside the root's C box.
  IntervalTree u(7, 2);
  els.erase(els.begin());
  u.InsertAll(els);
  ASSERT_GT(u.slot(4).size(), 0u);
  const Box leaf = u.slot(4).SubtreeBox();
  EXPECT_GT(u.PrivateShare(4), 0.5);
  const Vec3 p = leaf.Center();
  EXPECT_FALSE(u.SegmentNeedsAncestors(4, p, p + Vec3(0, 1e-3, 0)));
}

// Property test: random scenes of every shape, slot counts from 1 to 255,
// thousands of random inserts, removes and moves; after every operation
// every rule holds at every slot, the stored boxes equal the true hulls,
// and every element is stored exactly once and can be found.
struct PropertyCase {
  Shape shape;
  Slot slots;
};

void PrintTo(const PropertyCase& c, std::ostream* os) {
  *os << ShapeName(c.shape) << " N=" << c.slots;
}

class TreeProperty : public ::testing::TestWithParam<PropertyCase> {};

TEST_P(TreeProperty, RandomEditSequencesKeepEveryInvariant) {
  const PropertyCase& pc = GetParam();
  const uint32_t seed = 1000 * static_cast<uint32_t>(pc.shape) + pc.slots;
  Generator gen(pc.shape, seed);
  std::mt19937 rng(seed);
  absl::flat_hash_map<ElementId, Box> live;
  std::vector<TreeElement> initial;
  const int n0 = 300;
  for (ElementId i = 0; i < n0; ++i) {
    initial.push_back({i, PaddedBox(gen.Next(i))});
    live[i] = initial.back().box;
  }
  IntervalTree t(pc.slots, IntervalTree::DefaultCapacity(n0, pc.slots));
  t.InsertAll(initial);
  ASSERT_TRUE(t.CheckInvariants().ok()) << t.CheckInvariants();
  ElementId next = n0;
  std::vector<ElementId> order;
  for (ElementId i = 0; i < n0; ++i) order.push_back(i);
  const int ops = 3000;
  for (int op = 0; op < ops; ++op) {
    const int kind = std::uniform_int_distribution<int>(0, 2)(rng);
    if (kind != 0 && !live.empty()) {
      // A random live id, chosen independently of hash-map order.
      const ElementId id = order[std::uniform_int_distribution<size_t>(0, order.size() - 1)(rng)];
      const Box old = live.at(id);
      if (kind == 1) {
        ASSERT_TRUE(t.Remove(id, old).ok()) << "op " << op;
        live.erase(id);
        order.erase(std::find(order.begin(), order.end(), id));
      } else {
        const Box nb = PaddedBox(gen.Next(id));
        ASSERT_TRUE(t.Move(id, old, nb).ok()) << "op " << op;
        live[id] = nb;
      }
    } else {
      const TreeElement e{next++, PaddedBox(gen.Next(next))};
      ASSERT_TRUE(t.Insert(e).ok()) << "op " << op;
      live[e.id] = e.box;
      order.push_back(e.id);
    }
    absl::Status st = t.CheckInvariants();
    ASSERT_TRUE(st.ok()) << ShapeName(pc.shape) << " N=" << pc.slots << " op " << op << " kind "
                         << kind << ": " << st;
    ASSERT_EQ(t.Balance().elements, live.size()) << "op " << op;
  }
  for (const auto& [id, box] : live)
    ASSERT_TRUE(t.Locate(id, box).has_value()) << "lost element " << id;
}

std::vector<PropertyCase> PropertyCases() {
  std::vector<PropertyCase> cases;
  for (Shape s : {Shape::kUniform, Shape::kClustered, Shape::kSameBox, Shape::kHugePlusUniform,
                  Shape::kFlat, Shape::kFar, Shape::kTiny})
    for (Slot n : {1u, 2u, 3u, 6u, 7u, 15u, 40u, 63u, 128u, 255u}) cases.push_back({s, n});
  return cases;
}

INSTANTIATE_TEST_SUITE_P(Shapes, TreeProperty, ::testing::ValuesIn(PropertyCases()),
                         [](const ::testing::TestParamInfo<PropertyCase>& i) {
                           return std::string(ShapeName(i.param.shape)) == "far1e5"
                                      ? "far_N" + std::to_string(i.param.slots)
                                  : std::string(ShapeName(i.param.shape)) == "tiny1e-4"
                                      ? "tiny_N" + std::to_string(i.param.slots)
                                      : std::string(ShapeName(i.param.shape)) + "_N" +
                                            std::to_string(i.param.slots);
                         });

// An empty tree places as the cluster streams: by boundaries chosen from
// a sample. Whatever the sample missed, every rule holds and every element
// is stored once; on spread-out scenes the shares are even, on stacked
// ones the straddlers stay where they must.
TEST(IntervalTree, PlacementByBoundariesKeepsTheRulesAndBalances) {
  for (Shape shape : {Shape::kUniform, Shape::kClustered, Shape::kFlat, Shape::kSameBox,
                      Shape::kFar, Shape::kTiny}) {
    for (Slot n : {3u, 10u, 15u, 63u}) {
      Generator gen(shape, 77 + n);
      std::vector<TreeElement> els;
      for (ElementId i = 0; i < 4000; ++i) els.push_back({i, PaddedBox(gen.Next(i))});
      IntervalTree t(n, IntervalTree::DefaultCapacity(els.size(), n));
      t.InsertAll(els);
      ASSERT_TRUE(t.CheckInvariants().ok())
          << ShapeName(shape) << " N=" << n << ": " << t.CheckInvariants();
      const TreeBalance b = t.Balance();
      ASSERT_EQ(b.elements, els.size());
      if (n <= 15 && (shape == Shape::kUniform || shape == Shape::kFar || shape == Shape::kTiny)) {
        EXPECT_LE(b.max_over_mean, 1.25) << ShapeName(shape) << " N=" << n;
      }
      if (shape == Shape::kSameBox) {
        EXPECT_EQ(t.slot(1).size(), els.size());
      }
    }
  }
}

// Every slot count from 1 to 255 builds a valid tree.
TEST(TreeProperty, EverySlotCountFrom1To255) {
  for (Slot n = 1; n <= 255; ++n) {
    Generator gen(Shape::kUniform, n);
    std::vector<TreeElement> els;
    for (ElementId i = 0; i < 400; ++i) els.push_back({i, PaddedBox(gen.Next(i))});
    IntervalTree t(n, IntervalTree::DefaultCapacity(els.size(), n));
    t.InsertAll(els);
    absl::Status st = t.CheckInvariants();
    ASSERT_TRUE(st.ok()) << "N=" << n << ": " << st;
    ASSERT_EQ(t.Balance().elements, 400u);
  }
}

}  // namespace
}  // namespace treeray
