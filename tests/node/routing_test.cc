#include "node/routing.h"

#include <gtest/gtest.h>

#include <random>

#include "common/interval_tree.h"

namespace treeray {
namespace {

// The tree-pruned search must give exactly the route the plain scan
// gives (same slots, same entry distances, same order), on random trees
// with empty slots, coincident and nested boxes, and random segments.
TEST(RoutingTable, TreeSearchEqualsTheScanOfEverySlot) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  // (Sparse: a big tree with few slots holding elements, which Plan plans
  // by the pass over its non-empty boxes.)
  for (const auto& [n, sparse] : std::vector<std::pair<Slot, bool>>{{1, false},
                                                                    {2, false},
                                                                    {3, false},
                                                                    {7, false},
                                                                    {15, false},
                                                                    {63, false},
                                                                    {255, false},
                                                                    {1000, false},
                                                                    {255, true}}) {
    std::vector<Box> boxes(n + 1);
    for (Slot k = 1; k <= n; ++k) {
      const bool holds_nothing = sparse ? rng() % 8 != 0 : rng() % 5 == 0;
      if (holds_nothing) continue;
      const Vec3 c(5 * u(rng), 5 * u(rng), 5 * u(rng));
      const Vec3 h = glm::abs(Vec3(u(rng), u(rng), u(rng)));
      boxes[k] = Box{c - h, c + h};
      if (k > 1 && rng() % 7 == 0) boxes[k] = boxes[k - 1];  // coincident with a neighbour
    }
    const RoutingTable table(boxes);
    for (int r = 0; r < 500; ++r) {
      const Vec3 o(8 * u(rng), 8 * u(rng), 8 * u(rng));
      Vec3 d = glm::normalize(Vec3(u(rng), u(rng), u(rng)));
      if (r % 10 == 0) d = Vec3(0, 0, 1);  // axis-parallel
      const double limit = r % 3 == 0 ? kInfinity : 20 * std::abs(u(rng));
      double after_t = -kInfinity;
      Slot after = 0;
      for (int stop = 0; stop <= static_cast<int>(n); ++stop) {
        const auto a = table.Next(o, d, 0, limit, after_t, after);
        const auto b = table.NextByScan(o, d, 0, limit, after_t, after);
        ASSERT_EQ(a.has_value(), b.has_value()) << "n " << n << " ray " << r << " stop " << stop;
        if (!a) break;
        ASSERT_EQ(a->slot, b->slot) << "n " << n << " ray " << r << " stop " << stop;
        ASSERT_EQ(a->t_entry, b->t_entry);
        after_t = a->t_entry;
        after = a->slot;
      }
      // The planned route is every stop of the scan, in its order, whether
      // planned by one pass over every box or by the descent.
      Route route, by_descent;
      table.Plan(o, d, 0, limit, route);
      table.PlanByDescent(o, d, 0, limit, by_descent);
      ASSERT_TRUE(route == by_descent) << "n " << n << " ray " << r;
      after_t = -kInfinity;
      after = 0;
      for (size_t i = route.size(); i-- > 0;) {
        const auto b = table.NextByScan(o, d, 0, limit, after_t, after);
        ASSERT_TRUE(b.has_value()) << "n " << n << " ray " << r;
        ASSERT_EQ(route[i], b->slot) << "n " << n << " ray " << r;
        after_t = b->t_entry;
        after = b->slot;
      }
      ASSERT_FALSE(table.NextByScan(o, d, 0, limit, after_t, after).has_value())
          << "n " << n << " ray " << r;
    }
  }
}

// On trees balanced by the interval rules, a short segment that begins at
// an element (a shadow ray towards a near light, say) is often inside a
// private area: its route is then searched from that subtree, and it is
// still exactly the scan's route. The early starts are counted.
TEST(RoutingTable, PrivateAreaStartsGiveTheScansRoute) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0, 1);
  for (Slot n : {3u, 15u, 63u, 255u}) {
    std::vector<TreeElement> elements;
    for (ElementId id = 0; id < 40 * n; ++id) {
      const Vec3 c(100 * u(rng), 100 * u(rng), 100 * u(rng));
      const double r = 0.05 + 0.5 * u(rng);
      elements.push_back({id, Box{c - Vec3(r), c + Vec3(r)}});
    }
    IntervalTree tree(n, IntervalTree::DefaultCapacity(elements.size(), n));
    tree.InsertAll(elements);
    ASSERT_TRUE(tree.CheckInvariants().ok());
    std::vector<Box> boxes(n + 1);
    std::vector<Slot> slot_of(elements.size(), 0);
    for (Slot k = 1; k <= n; ++k) {
      if (tree.slot(k).size() > 0) boxes[k] = tree.slot(k).CBox();
      for (const auto& [id, box] : tree.slot(k).elements()) slot_of[id] = k;
    }
    const RoutingTable table(boxes);
    int private_starts = 0, rays = 0;
    for (const TreeElement& e : elements) {
      if (rng() % 4 != 0) continue;
      ++rays;
      const Vec3 o = e.box.Center();
      const Vec3 d = glm::normalize(Vec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5));
      const double limit = 2 * u(rng);
      Route route;
      const Slot from = table.Plan(o, d, 1e-6, limit, route, slot_of[e.id]);
      Route by_descent;
      EXPECT_EQ(table.PlanByDescent(o, d, 1e-6, limit, by_descent, slot_of[e.id]), from);
      ASSERT_TRUE(route == by_descent) << "n " << n << " element " << e.id;
      if (from != kRootSlot) {
        ++private_starts;
        // The early start is right only if nothing outside its subtree is met.
        for (Slot k = 1; k <= n; ++k) {
          bool below = false;
          for (Slot a = k; a >= from && !below; a = ParentSlot(a)) {
            below = a == from;
            if (a == kRootSlot) break;
          }
          if (!below) {
            ASSERT_FALSE(table.Meets(k, o, d, 1e-6, limit)) << "n " << n << " slot " << k;
          }
        }
      }
      double after_t = -kInfinity;
      Slot after = 0;
      for (size_t i = route.size(); i-- > 0;) {
        const auto b = table.NextByScan(o, d, 1e-6, limit, after_t, after);
        ASSERT_TRUE(b.has_value()) << "n " << n << " element " << e.id;
        ASSERT_EQ(route[i], b->slot) << "n " << n << " element " << e.id;
        after_t = b->t_entry;
        after = b->slot;
      }
      ASSERT_FALSE(table.NextByScan(o, d, 1e-6, limit, after_t, after).has_value()) << "n " << n;
      // A ray without an end is never inside a box: searched from the root.
      EXPECT_EQ(table.Plan(o, d, 1e-6, kInfinity, route, slot_of[e.id]), kRootSlot);
    }
    // Leaves hold most elements and most of their space is theirs alone.
    EXPECT_GT(private_starts, rays / 4) << "n " << n << ": " << private_starts << " of " << rays;
    std::printf("N = %u: %d of %d short rays searched from a private area\n", n, private_starts,
                rays);
  }
}

// Per stop it tests boxes near the ray, not every slot: a ray through a
// 1023-slot tree of thin slabs tests a few dozen boxes.
TEST(RoutingTable, TreeSearchTestsFarFewerBoxesThanSlots) {
  const Slot n = 1023;
  std::vector<Box> boxes(n + 1);
  // Leaves tile the unit cube's x axis; inner slots hold thin slabs.
  for (Slot k = 1; k <= n; ++k) {
    const int depth = SlotDepth(k);
    const double width = 1.0 / (1 << depth), x0 = (k - (1u << depth)) * width;
    boxes[k] = Box{Vec3(x0 + 0.45 * width, 0, 0), Vec3(x0 + 0.55 * width, 1, 1)};
  }
  const RoutingTable table(boxes);
  uint64_t tests = 0;
  const auto first =
      table.Next(Vec3(0.5, 0.5, -1), Vec3(0, 0, 1), 0, kInfinity, -kInfinity, 0, &tests);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->slot, 1u);  // the root's slab holds x = 0.5; all boxes are entered at z = 0
  EXPECT_EQ(
      first->t_entry,
      table.NextByScan(Vec3(0.5, 0.5, -1), Vec3(0, 0, 1), 0, kInfinity, -kInfinity, 0)->t_entry);
  EXPECT_LT(tests, 100u) << "of " << n << " slots";
}

}  // namespace
}  // namespace treeray
