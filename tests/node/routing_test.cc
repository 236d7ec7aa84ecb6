#include "node/routing.h"

#include <gtest/gtest.h>

#include <random>

namespace treeray {
namespace {

// The tree-pruned search must give exactly the route the plain scan
// gives (same slots, same entry distances, same order), on random trees
// with empty slots, coincident and nested boxes, and random segments.
TEST(RoutingTable, TreeSearchEqualsTheScanOfEverySlot) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1, 1);
  for (Slot n : {1u, 2u, 3u, 7u, 15u, 63u, 255u, 1000u}) {
    std::vector<Box> boxes(n + 1);
    for (Slot k = 1; k <= n; ++k) {
      if (rng() % 5 == 0) continue;  // holds nothing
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
      // The planned route is every stop of the scan, in its order.
      Route route;
      table.Plan(o, d, 0, limit, route);
      after_t = -kInfinity;
      after = 0;
      for (size_t i = route.size(); i-- > 0;) {
        const auto b = table.NextByScan(o, d, 0, limit, after_t, after);
        ASSERT_TRUE(b.has_value()) << "n " << n << " ray " << r;
        ASSERT_EQ(route[i], b->slot) << "n " << n << " ray " << r;
        after_t = b->t_entry;
        after = b->slot;
      }
      ASSERT_FALSE(table.NextByScan(o, d, 0, limit, after_t, after).has_value()) << "n " << n << " ray " << r;
    }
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
  const auto first = table.Next(Vec3(0.5, 0.5, -1), Vec3(0, 0, 1), 0, kInfinity, -kInfinity, 0, &tests);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->slot, 1u);  // the root's slab holds x = 0.5; all boxes are entered at z = 0
  EXPECT_EQ(first->t_entry, table.NextByScan(Vec3(0.5, 0.5, -1), Vec3(0, 0, 1), 0, kInfinity, -kInfinity, 0)->t_entry);
  EXPECT_LT(tests, 100u) << "of " << n << " slots";
}

}  // namespace
}  // namespace treeray
