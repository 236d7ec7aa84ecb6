// Copies (node/slot_copies.h), of ancestors' sets or of the whole scene,
// and primaries issued by every slot (FrameSetup.spread_primaries): each
// alone and both together leave the image bit for bit as it was, in both
// modes; the copies are tested (fewer packets travel; with the whole
// scene's, none), each slot issues camera rays, and every copy equals its
// source, which the tree check can tell when it does not.
#include <gtest/gtest.h>

#include "cli/tree_report.h"
#include "cluster/scene_wire.h"
#include "common/scene_loader.h"
#include "coordinator/coordinator.h"
#include "coordinator/embedded_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

// `whole`: a small scene's copies are of the whole scene, else of
// ancestors' sets only.
absl::StatusOr<FrameResult> Render(const std::string& name, int nodes, RecursionMode mode,
                                   bool copies, bool spread, bool whole) {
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
  o.whole_copy_bytes = whole ? kWholeSceneCopyBytes : 0;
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
      auto plain = Render(scene, nodes, mode, false, false, false);
      ASSERT_TRUE(plain.ok()) << plain.status();
      EXPECT_EQ(plain->stats.totals.copy_tests, 0u) << what;
      struct Way {
        bool copies, spread, whole;
      };
      for (const Way& way :
           {Way{true, false, false}, Way{false, true, false}, Way{true, true, false},
            Way{true, false, true}, Way{true, true, true}}) {
        auto r = Render(scene, nodes, mode, way.copies, way.spread, way.whole);
        ASSERT_TRUE(r.ok()) << r.status();
        const std::string how =
            absl::StrCat(what, way.copies ? " copies" : "", way.whole ? " whole" : "",
                         way.spread ? " spread" : "");
        EXPECT_TRUE(r->image.pixels == plain->image.pixels) << how;
        EXPECT_EQ(r->stats.counters.TotalRays(), plain->stats.counters.TotalRays()) << how;
        if (way.copies) {
          EXPECT_GT(r->stats.totals.copy_tests, 0u) << how;
          EXPECT_LT(r->stats.totals.forwards, plain->stats.totals.forwards) << how;
        }
        // With the whole scene at every slot a ray meets no other slot.
        if (way.whole) {
          EXPECT_EQ(r->stats.totals.forwards, 0u) << how;
        }
        const bool spread = way.spread;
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

// What the 7 slots hold after one 32 x 24 frame of a project scene with
// copies of at most `whole_copy_bytes` whole (0: ancestors' sets only).
struct Held {
  std::vector<wire::NodeStatus> slots;
  uint64_t revision = 0;  // the copies frames test
  uint64_t elements = 0;
  FrameStats stats;
  size_t copies = 0;  // of that revision, over every slot
};

absl::StatusOr<Held> HoldCopies(const std::string& name, uint64_t whole_copy_bytes) {
  auto scene = LoadSceneFile(::treeray::testing::ScenePath(name));
  if (!scene.ok()) return scene.status();
  scene->image.width = 32;
  scene->image.height = 24;
  RenderOptions o;
  o.nodes = 7;
  o.threads = 2;
  o.whole_copy_bytes = whole_copy_bytes;
  auto cluster = EmbeddedCluster::Start(o);
  if (!cluster.ok()) return cluster.status();
  Coordinator& c = (*cluster)->coordinator();
  c.LoadScene(*std::move(scene), std::nullopt);
  auto frame = (*cluster)->Render();
  if (!frame.ok()) return frame.status();
  auto slots = c.InspectSlots();
  if (!slots.ok()) return slots.status();
  Held h{*std::move(slots), c.CopiesRevision(), c.element_count(), frame->stats, 0};
  for (const wire::NodeStatus& s : h.slots)
    if (s.copies_revision() == h.revision) h.copies += s.copies_size();
  return h;
}

TEST(Copies, EveryCopyEqualsItsSourceAndTheCheckSeesOneThatDoesNot) {
  auto h = HoldCopies("bunny.json", 0);  // ancestors' sets
  ASSERT_TRUE(h.ok()) << h.status();
  const uint64_t revision = h->revision;
  ASSERT_NE(revision, 0u);
  EXPECT_EQ(h->copies, 10u) << "each slot below the root holds a copy of each ancestor's set";
  EXPECT_TRUE(CheckTreeInvariants(h->slots, h->elements, revision).ok());
  // A copy that differs from its source by one element is found.
  std::vector<wire::NodeStatus> bad = h->slots;
  bad[4].mutable_copies(0)->set_fingerprint(bad[4].copies(0).fingerprint() + 1);
  const absl::Status st = CheckTreeInvariants(bad, h->elements, revision);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("slot 5 (LRC): copy of slot"), std::string::npos) << st;
  // Copies of another revision are tested by no frame, and not checked.
  EXPECT_TRUE(CheckTreeInvariants(bad, h->elements, revision + 1).ok());
}

// The coordinator reads no set for a whole scene's copies when the
// elements' count alone shows they take more than the cap: that holds only
// if no record is smaller than kMinRecordBytes.
TEST(Copies, NoRecordIsSmallerThanTheLeastTheCoordinatorCounts) {
  for (ElementKind kind : {ElementKind::kSphere, ElementKind::kBox, ElementKind::kTriangle}) {
    Element e;
    e.kind = kind;
    e.radius = 1;
    ElementBatchWriter w;
    w.Add(0, e);
    const size_t bytes = w.Take().records().size();
    if (kind == ElementKind::kSphere) {
      EXPECT_EQ(bytes, kMinRecordBytes);
    } else {
      EXPECT_GT(bytes, kMinRecordBytes);
    }
  }
}

TEST(Copies, TheWholeSceneGoesToEverySlotOnlyWhenItIsSmall) {
  for (const uint64_t cap : {kWholeSceneCopyBytes, uint64_t{1} << 20}) {
    auto h = HoldCopies("bunny.json", cap);
    ASSERT_TRUE(h.ok()) << h.status();
    ASSERT_NE(h->revision, 0u);
    EXPECT_TRUE(CheckTreeInvariants(h->slots, h->elements, h->revision).ok());
    if (cap == uint64_t{1} << 20) {  // the bunny's 69k triangles take more
      EXPECT_EQ(h->copies, 10u) << "ancestors' sets only";
      continue;
    }
    EXPECT_EQ(h->copies, 49u) << "each of 7 slots holds a copy of every slot's set, its own too";
    // A copy of a slot that is not an ancestor, one element off, is found.
    std::vector<wire::NodeStatus> bad = h->slots;
    for (wire::HeldCopy& c : *bad[1].mutable_copies())
      if (c.of_slot() == 3) c.set_elements(c.elements() - 1);
    const absl::Status st = CheckTreeInvariants(bad, h->elements, h->revision);
    EXPECT_FALSE(st.ok());
    EXPECT_NE(st.message().find("slot 2 (LC): copy of slot 3"), std::string::npos) << st;
  }
}

// spheres.json's leaves hold nothing of their own: their empty sets are
// copied too (as one empty batch each), so every slot holds the whole
// scene and traces its runs as one slot does.
TEST(Copies, EmptySetsAreCopiedSoThatEverySlotHoldsTheWholeScene) {
  auto h = HoldCopies("spheres.json", kWholeSceneCopyBytes);
  ASSERT_TRUE(h.ok()) << h.status();
  size_t empty_slots = 0;
  for (const wire::NodeStatus& s : h->slots) empty_slots += s.elements() == 0;
  EXPECT_GT(empty_slots, 0u) << "the test shows nothing";
  EXPECT_EQ(h->copies, 49u);
  EXPECT_TRUE(CheckTreeInvariants(h->slots, h->elements, h->revision).ok());
  // Traced as runs on the copies: no ray visits a slot's own set.
  EXPECT_EQ(h->stats.totals.visits, 0u);
  EXPECT_EQ(h->stats.totals.forwards, 0u);
  EXPECT_GT(h->stats.totals.copy_tests, 0u);
}

}  // namespace
}  // namespace treeray
