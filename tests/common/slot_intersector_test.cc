#include "common/slot_intersector.h"

#include <gtest/gtest.h>

#include <memory>
#include <numeric>
#include <random>

namespace treeray {
namespace {

// A random element near the unit cube: a triangle (some slivers), a
// sphere or a box.
Element RandomElement(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1, 1), small(0.02, 0.15);
  const Vec3 c(u(rng), u(rng), u(rng));
  Element e;
  switch (rng() % 3) {
    case 0: {
      e.kind = ElementKind::kTriangle;
      const double s = small(rng);
      e.v = {c, c + Vec3(u(rng), u(rng), u(rng)) * s, c + Vec3(u(rng), u(rng), u(rng)) * s};
      if (rng() % 8 == 0) e.v[2] = e.v[0] + (e.v[1] - e.v[0]) * 0.5 + Vec3(0, 0, 1e-7);  // a sliver
      break;
    }
    case 1:
      e.kind = ElementKind::kSphere;
      e.v[0] = c;
      e.radius = small(rng);
      break;
    default: {
      e.kind = ElementKind::kBox;
      const Vec3 h(small(rng), small(rng), small(rng));
      e.v[0] = c - h;
      e.v[1] = c + h;
    }
  }
  return e;
}

// Rays through the scene's cube from outside and from within, most of them
// aimed at a point of an element so that many hit.
std::vector<RaySegment> RandomRays(std::mt19937_64& rng, const ElementStore& store, int n) {
  std::uniform_real_distribution<double> u(-1.5, 1.5), t(0.5, 4);
  std::vector<RaySegment> rays;
  for (int i = 0; i < n; ++i) {
    RaySegment r;
    r.origin = Vec3(u(rng), u(rng), u(rng)) * (i % 2 == 0 ? 2.0 : 1.0);
    Vec3 to(u(rng), u(rng), u(rng));
    if (store.size() > 0 && i % 4 != 3) to = store.Bounds(rng() % store.size()).Center();
    r.dir = glm::normalize(to - r.origin);
    if (i % 5 == 0) r.tmax = t(rng);
    rays.push_back(r);
  }
  return rays;
}

// `n` random elements, ids 0..n-1.
ElementStore RandomStore(std::mt19937_64& rng, ElementId n) {
  ElementStore store;
  for (ElementId id = 0; id < n; ++id) store.Add(id, RandomElement(rng));
  return store;
}

void ExpectSameAnswers(const SlotIntersector& edited, const SlotIntersector& whole,
                       const std::vector<RaySegment>& rays, int step) {
  for (size_t i = 0; i < rays.size(); ++i) {
    const Hit a = edited.Nearest(rays[i]), b = whole.Nearest(rays[i]);
    ASSERT_EQ(a.element, b.element) << "edit " << step << " ray " << i;
    ASSERT_EQ(a.t, b.t) << "edit " << step << " ray " << i;
    ASSERT_EQ(edited.Occluded(rays[i]), whole.Occluded(rays[i])) << "edit " << step << " ray " << i;
    if (b.valid()) {  // a best given: only what beats it comes back
      const Hit c = edited.Nearest(rays[i], b.t, b.element + 1),
                d = whole.Nearest(rays[i], b.t, b.element + 1);
      ASSERT_EQ(c.element, d.element) << "edit " << step << " ray " << i;
    }
  }
  constexpr size_t kP = SlotIntersector::kPacket;
  for (size_t b = 0; b + kP <= rays.size(); b += kP) {
    double best_t[kP];
    ElementId best[kP];
    for (size_t k = 0; k < kP; ++k) best_t[k] = kInfinity, best[k] = kNoElement;
    Hit ha[kP], hb[kP];
    edited.NearestPacket(&rays[b], kP, best_t, best, ha, b % 16 == 0);
    whole.NearestPacket(&rays[b], kP, best_t, best, hb, b % 16 == 0);
    bool oa[kP], ob[kP];
    edited.OccludedPacket(&rays[b], kP, oa);
    whole.OccludedPacket(&rays[b], kP, ob);
    for (size_t k = 0; k < kP; ++k) {
      ASSERT_EQ(ha[k].element, hb[k].element) << "edit " << step << " packet ray " << b + k;
      ASSERT_EQ(ha[k].t, hb[k].t) << "edit " << step << " packet ray " << b + k;
      ASSERT_EQ(oa[k], ob[k]) << "edit " << step << " packet ray " << b + k;
    }
  }
}

// Seeded edit sequences, as a slot's edits make them: entries removed,
// kept ids changed, new elements (some exact copies of kept ones, so ties
// between the layers are decided by id) after the kept ones. After every
// edit the edited intersector answers every query as a whole build over
// the same store does, bit for bit. Each store is freed once the next
// edit is built (ASan: no layer reads a store it was built over).
TEST(SlotIntersectorTest, EditedAnswersAsAWholeBuild) {
  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  for (uint64_t seed : {1u, 2u, 3u}) {
    std::mt19937_64 rng(seed);
    auto store = std::make_shared<ElementStore>();
    for (ElementId id = 0; id < 600; ++id) store->Add(id * 2, RandomElement(rng));
    auto x = SlotIntersector::Build(*device, *store, 8);
    ASSERT_TRUE(x.ok()) << x.status();
    std::unique_ptr<SlotIntersector> now = *std::move(x);
    int layered = 0, whole = 0;
    ElementId next_id = 5000;
    for (int step = 0; step < 40; ++step) {
      // Small edits mostly; every 10th a big one, past the rebuild share.
      const bool big = step % 10 == 9;
      std::vector<char> gone(store->size(), 0);
      const size_t removals = big ? store->size() / 3 : rng() % 12;
      for (size_t k = 0; k < removals; ++k) gone[rng() % store->size()] = 1;
      std::vector<ElementId> ids(store->size());
      const bool renumber = step % 3 == 1;
      for (size_t i = 0; i < ids.size(); ++i) ids[i] = store->id(i) + (renumber ? 1 : 0);
      auto edited = std::make_shared<ElementStore>(store->Without(gone, ids));
      const size_t added = big ? 200 : rng() % 10;
      for (size_t k = 0; k < added; ++k) {
        if (k % 3 == 0 && edited->size() > 0) {
          const size_t copy = rng() % edited->size();
          edited->Add(rng() % 2 == 0 ? edited->id(copy) + 100000 : next_id++, edited->Get(copy));
        } else {
          edited->Add(next_id++, RandomElement(rng));
        }
      }
      // Ids stay unique: copies take ids far above the rest.
      auto e = SlotIntersector::Edited(*now, gone, *edited);
      ASSERT_TRUE(e.ok()) << e.status();
      now = *std::move(e);
      store = edited;  // the store before is freed here
      (now->whole() ? whole : layered) += 1;
      // What is built: all of the store, or what came since the last whole build.
      if (now->whole()) {
        EXPECT_EQ(now->built(), store->size()) << "seed " << seed << " edit " << step;
      } else {
        EXPECT_LE(now->built(), SlotIntersector::kRebuildShare * store->size())
            << "seed " << seed << " edit " << step;
      }
      auto fresh = SlotIntersector::Build(*device, *store, 8);
      ASSERT_TRUE(fresh.ok()) << fresh.status();
      ExpectSameAnswers(*now, **fresh, RandomRays(rng, *store, 160), step);
    }
    EXPECT_GT(layered, 20) << "seed " << seed;
    EXPECT_GT(whole, 2) << "seed " << seed;
  }
}

TEST(SlotIntersectorTest, AnEditBuildsOnlyWhatItAdds) {
  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  std::mt19937_64 rng(7);
  const ElementStore store = RandomStore(rng, 1000);
  auto x = SlotIntersector::Build(*device, store, 8);
  ASSERT_TRUE(x.ok()) << x.status();
  EXPECT_TRUE((*x)->whole());
  EXPECT_EQ((*x)->built(), 1000u);
  std::vector<char> gone(1000, 0);
  for (int i : {3, 500, 999}) gone[i] = 1;
  ElementStore edited = store.Without(gone);
  for (ElementId id = 1000; id < 1005; ++id) edited.Add(id, RandomElement(rng));
  auto e = SlotIntersector::Edited(**x, gone, edited);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_FALSE((*e)->whole());
  EXPECT_EQ((*e)->built(), 5u);
  EXPECT_EQ((*e)->size(), 1002u);
  // Only additions, nothing removed: the whole build is shared as it is.
  ElementStore more = edited.Without({});
  more.Add(2000, RandomElement(rng));
  auto m = SlotIntersector::Edited(**e, {}, more);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ((*m)->built(), 6u);
  EXPECT_FALSE((*m)->whole());
  // Past the share: whole again.
  ElementStore big = more.Without({});
  for (ElementId id = 3000; id < 3400; ++id) big.Add(id, RandomElement(rng));
  auto b = SlotIntersector::Edited(**m, {}, big);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_TRUE((*b)->whole());
  EXPECT_EQ((*b)->built(), big.size());
}

// Margins derived from the elements (reach 0) must cover what a whole
// build over the edited store derives: an element added far beyond them
// makes the edit build whole.
TEST(SlotIntersectorTest, ADerivedReachThatGrowsBuildsWhole) {
  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  std::mt19937_64 rng(11);
  const ElementStore store = RandomStore(rng, 100);
  auto x = SlotIntersector::Build(*device, store, 0);
  ASSERT_TRUE(x.ok()) << x.status();
  ElementStore near = store.Without({});
  near.Add(100, RandomElement(rng));
  auto e = SlotIntersector::Edited(**x, {}, near);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_FALSE((*e)->whole());
  ElementStore far = near.Without({});
  Element big = RandomElement(rng);
  big.kind = ElementKind::kSphere;
  big.v[0] = Vec3(1000, 0, 0);
  big.radius = 1;
  far.Add(101, big);
  auto f = SlotIntersector::Edited(**e, {}, far);
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_TRUE((*f)->whole());
  // From an empty slot: whole, not an error.
  ElementStore none;
  auto empty = SlotIntersector::Build(*device, none, 0);
  ASSERT_TRUE(empty.ok()) << empty.status();
  auto filled = SlotIntersector::Edited(**empty, {}, store);
  ASSERT_TRUE(filled.ok()) << filled.status();
  EXPECT_TRUE((*filled)->whole());
}

TEST(SlotIntersectorTest, RemovalFlagsMustMatchTheStoreBefore) {
  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  std::mt19937_64 rng(9);
  const ElementStore store = RandomStore(rng, 10);
  auto x = SlotIntersector::Build(*device, store, 8);
  ASSERT_TRUE(x.ok()) << x.status();
  auto e = SlotIntersector::Edited(**x, std::vector<char>(9, 0), store);
  EXPECT_EQ(e.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("9 removal flags for 10 entries"), std::string::npos)
      << e.status();
  // Fewer entries than kept: not an edit of this store.
  ElementStore fewer;
  for (ElementId id = 0; id < 5; ++id) fewer.Add(id, store.Get(id));
  EXPECT_FALSE(SlotIntersector::Edited(**x, {}, fewer).ok());
}

}  // namespace
}  // namespace treeray
