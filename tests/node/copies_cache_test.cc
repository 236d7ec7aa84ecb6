// Slots of one process share one geometry for the same copies: it is
// built once per (revision, sources), also when slots ask at once, built
// again once no slot holds it, and a failed build is not kept.
#include "node/copies_cache.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace treeray {
namespace {

absl::StatusOr<std::shared_ptr<const SlotGeometry>> Empty(std::atomic<int>& builds) {
  ++builds;
  auto device = EmbreeDevice::Create();
  if (!device.ok()) return device.status();
  auto g = SlotGeometry::Create(*device, std::make_shared<const ElementStore>(), ShadingContext{});
  if (!g.ok()) return g.status();
  return std::shared_ptr<const SlotGeometry>(*std::move(g));
}

TEST(CopiesCache, OneBuildServesEverySlotThatHoldsTheSameSets) {
  std::atomic<int> builds = 0;
  const std::vector<SlotCopies::Source> sources = {{1, 10, 111}, {2, 5, 222}};
  auto build = [&] { return Empty(builds); };
  // Eight slots at once: one builds, the others wait for it.
  std::vector<std::shared_ptr<const SlotGeometry>> held(8);
  std::vector<std::thread> slots;
  for (size_t i = 0; i < held.size(); ++i)
    slots.emplace_back([&, i] {
      auto g = CopiesCache::GetOrBuild(41, sources, build);
      if (g.ok()) held[i] = *g;
    });
  for (std::thread& t : slots) t.join();
  EXPECT_EQ(builds.load(), 1);
  for (const auto& g : held) EXPECT_EQ(g, held[0]);
  // Another revision, or another fingerprint, is another geometry.
  auto other = CopiesCache::GetOrBuild(42, sources, build);
  ASSERT_TRUE(other.ok());
  EXPECT_NE(*other, held[0]);
  std::vector<SlotCopies::Source> changed = sources;
  changed[1].fingerprint += 1;
  auto differs = CopiesCache::GetOrBuild(41, changed, build);
  ASSERT_TRUE(differs.ok());
  EXPECT_NE(*differs, held[0]);
  EXPECT_EQ(builds.load(), 3);
  // Once no slot holds it, the next asks build again.
  held.clear();
  auto again = CopiesCache::GetOrBuild(41, sources, build);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(builds.load(), 4);
  // A build that fails is not kept: the next one builds.
  auto failed = CopiesCache::GetOrBuild(43, sources, [&] {
    ++builds;
    return absl::StatusOr<std::shared_ptr<const SlotGeometry>>(absl::InternalError("no"));
  });
  EXPECT_FALSE(failed.ok());
  EXPECT_TRUE(CopiesCache::GetOrBuild(43, sources, build).ok());
  EXPECT_EQ(builds.load(), 6);
}

}  // namespace
}  // namespace treeray
