#include "node/placement.h"

#include <gtest/gtest.h>

#include <random>
#include <utility>
#include <vector>

#include "cluster/scene_wire.h"
#include "common/interval_tree.h"

namespace treeray {
namespace {

// A balancing slot holds only the elements its moves may reach, one by
// one, and the rest by their hull (SlotPlacement::MoveCandidates). Its
// moves must be those of a state holding every element: the same ids,
// in the same order, to the same sides; seeded shares with ties, equal
// boxes and a split that already sent some on.
TEST(SlotPlacement, BalancingOnTheMoveCandidatesMovesAsHoldingEveryElementWould) {
  for (uint32_t seed = 1; seed <= 12; ++seed) {
    SCOPED_TRACE(seed);
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1, 1);
    const uint32_t n = 200 + rng() % 2000;
    std::vector<Element> elements(n);
    for (uint32_t i = 0; i < n; ++i) {
      Element& e = elements[i];
      e.kind = ElementKind::kSphere;
      if (i > 0 && rng() % 6 == 0) {
        e = elements[rng() % i];  // the same box as one before it
        continue;
      }
      // Coarse centres: many equal lo and hi values on every axis.
      e.v[0] = Vec3(std::round(8 * u(rng)) / 4, std::round(8 * u(rng)) / 4, u(rng));
      e.radius = 0.05 + 0.2 * (rng() % 3);
    }
    SlotPlacement::Limits limits;
    limits.slot = kRootSlot;
    limits.slot_count = 3 + 4 * (seed % 2);  // slot 1 of 3 or of 7
    limits.capacity = n / (2 + seed % 4);
    limits.element_count = n;
    limits.materials = 1;
    if (seed % 3 == 0) limits.split = {-0.9, 0.9};  // some go on before any balancing
    std::vector<ElementId> sent[2];
    SlotPlacement placement(limits, [&](int side, wire::ElementBatch&& batch) {
      EXPECT_TRUE(DecodeElements(batch, n, 1, [&](ElementId id, const Element&, absl::string_view) {
                    sent[side].push_back(id);
                    return absl::OkStatus();
                  }).ok());
      return true;
    });
    ElementBatchWriter in;
    for (uint32_t i = 0; i < n; ++i) in.Add(i, elements[i]);
    ASSERT_TRUE(placement.Add(in.Take()).ok());
    ASSERT_TRUE(placement.Finish().ok());

    // The same share settled by a state that holds every element.
    SlotState full(kRootSlot, limits.slot_count);
    std::vector<ElementId> expected[2];
    Box sent_box[2];
    std::vector<TreeElement> kept;
    for (uint32_t i = 0; i < n; ++i) {
      const Box b = PaddedBox(elements[i].Bounds());
      const int side = SplitSide(limits.split, AxisInterval(b, DividingAxis(kRootSlot)));
      if (side < 0) {
        kept.push_back({i, b});
      } else {
        expected[side].push_back(i);
        sent_box[side].Extend(b);
      }
    }
    full.AcceptBatch(kept);
    for (int side = 0; side < 2; ++side)
      if (!expected[side].empty())
        full.SetChildSummary(side, sent_box[side], expected[side].size());
    uint64_t moves = 0;
    while (const auto m = full.SettleOne(limits.capacity)) {
      expected[m->side].push_back(m->element.id);
      ++moves;
    }
    EXPECT_EQ(sent[0], expected[0]);
    EXPECT_EQ(sent[1], expected[1]);
    if (seed % 3 != 0) {
      EXPECT_GT(moves, 0u) << "the share must need balancing";
    }
  }
}

}  // namespace
}  // namespace treeray
