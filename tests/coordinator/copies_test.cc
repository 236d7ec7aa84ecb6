// Ancestors' copies (node/slot_copies.h) and primaries issued by every
// slot (FrameSetup.spread_primaries): each alone and both together leave
// the image bit for bit as it was, in both modes; the copies are tested
// (fewer packets travel), each slot issues camera rays, and every copy
// equals its source, which the tree check can tell when it does not.
#include <gtest/gtest.h>

#include "cli/tree_report.h"
#include "common/scene_loader.h"
#include "coordinator/coordinator.h"
#include "coordinator/embedded_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

absl::StatusOr<FrameResult> Render(const std::string& name, int nodes, RecursionMode mode,
                                   bool copies, bool spread) {
  auto scene = LoadSceneFile(::treeray::testing::ScenePath(name));
  if (!scene.ok()) return scene.status();
  scene->image.width = 96;
  scene->image.height = 72;
  scene->render.spp = 2;
  RenderOptions o;
  o.nodes = nodes;
  o.threads = 2;
  o.mode = mode;
  o.copies = copies;
  o.spread_primaries = spread;
  return RenderFrame(*std::move(scene), o);
}

TEST(Copies, SameImageWithAndWithoutCopiesAndSpreadPrimaries) {
  // (scene, N): a mesh over a deep tree and spheres whose leaves hold
  // nothing of their own, only copies.
  for (const auto& [scene, nodes] :
       {std::pair{"bunny.json", 7}, {"bunny.json", 15}, {"spheres.json", 7}}) {
    for (RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn}) {
      const std::string what = absl::StrCat(scene, " N=", nodes, " ", RecursionModeName(mode));
      auto plain = Render(scene, nodes, mode, false, false);
      ASSERT_TRUE(plain.ok()) << plain.status();
      EXPECT_EQ(plain->stats.totals.copy_tests, 0u) << what;
      for (const auto& [copies, spread] : {std::pair{true, false}, {false, true}, {true, true}}) {
        auto r = Render(scene, nodes, mode, copies, spread);
        ASSERT_TRUE(r.ok()) << r.status();
        const std::string how =
            absl::StrCat(what, copies ? " copies" : "", spread ? " spread" : "");
        EXPECT_TRUE(r->image.pixels == plain->image.pixels) << how;
        EXPECT_EQ(r->stats.counters.TotalRays(), plain->stats.counters.TotalRays()) << how;
        if (copies) {
          EXPECT_GT(r->stats.totals.copy_tests, 0u) << how;
          EXPECT_LT(r->stats.totals.forwards, plain->stats.totals.forwards) << how;
        }
        if (spread) {  // runs are dealt in turn: every slot has some
          for (size_t k = 0; k < r->stats.per_slot.size(); ++k) {
            EXPECT_GT(r->stats.per_slot[k].trace.rays[static_cast<int>(RayType::kPrimary)], 0u)
                << how << " slot " << k + 1;
          }
        }
      }
    }
  }
}

TEST(Copies, EveryCopyEqualsItsSourceAndTheCheckSeesOneThatDoesNot) {
  auto scene = LoadSceneFile(::treeray::testing::ScenePath("bunny.json"));
  ASSERT_TRUE(scene.ok()) << scene.status();
  scene->image.width = 32;
  scene->image.height = 24;
  RenderOptions o;
  o.nodes = 7;
  o.threads = 2;
  auto cluster = EmbeddedCluster::Start(o);
  ASSERT_TRUE(cluster.ok()) << cluster.status();
  Coordinator& c = (*cluster)->coordinator();
  c.LoadScene(*std::move(scene), std::nullopt);
  ASSERT_TRUE((*cluster)->Render().ok());
  const uint64_t revision = c.CopiesRevision();
  ASSERT_NE(revision, 0u);
  auto slots = c.InspectSlots();
  ASSERT_TRUE(slots.ok()) << slots.status();
  size_t copies = 0;
  for (const wire::NodeStatus& s : *slots)
    if (s.copies_revision() == revision) copies += s.copies_size();
  EXPECT_EQ(copies, 10u) << "each slot below the root holds a copy of each ancestor's set";
  EXPECT_TRUE(CheckTreeInvariants(*slots, c.element_count(), revision).ok());
  // A copy that differs from its source by one element is found.
  std::vector<wire::NodeStatus> bad = *slots;
  bad[4].mutable_copies(0)->set_fingerprint(bad[4].copies(0).fingerprint() + 1);
  const absl::Status st = CheckTreeInvariants(bad, c.element_count(), revision);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("slot 5 (LRC): copy of slot"), std::string::npos) << st;
  // Copies of another revision are tested by no frame, and not checked.
  EXPECT_TRUE(CheckTreeInvariants(bad, c.element_count(), revision + 1).ok());
}

}  // namespace
}  // namespace treeray
