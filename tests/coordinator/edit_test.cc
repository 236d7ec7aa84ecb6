// Live edits in the embedded cluster: seeded edit sequences applied by the
// tree's rules match fresh renders of the edited scene bit for bit, keep
// every invariant on every slot, and a bad edit changes nothing.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "cli/tree_report.h"
#include "common/animation.h"
#include "common/image.h"
#include "common/scene_edits.h"
#include "common/scene_loader.h"
#include "coordinator/embedded_cluster.h"
#include "coordinator/scene_source.h"
#include "tests/testing/edit_sequences.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::EditSequence;
using ::treeray::testing::ScratchDir;

MeshResolver AsIs() {
  return [](const std::string& f) { return f; };
}

// The embedded cluster with `json` loaded from a file (editable) and placed.
std::unique_ptr<EmbeddedCluster> Loaded(const ScratchDir& dir, const std::string& json, int nodes,
                                        uint64_t capacity) {
  RenderOptions o;
  o.nodes = nodes;
  o.threads = 2;
  o.capacity = capacity;
  auto cluster = EmbeddedCluster::Start(o);
  EXPECT_TRUE(cluster.ok()) << cluster.status();
  const std::string path = dir.Write("scene.json", json);
  auto scene = ParseScene(json, AsIs());
  EXPECT_TRUE(scene.ok()) << scene.status();
  wire::SceneInfo info;
  info.set_elements(scene->elements.size());
  (*cluster)->coordinator().LoadScene(SceneSource::FromSceneFile(*std::move(scene), path, AsIs()),
                                      0, info);
  EXPECT_TRUE((*cluster)->coordinator().Place().ok());
  return *std::move(cluster);
}

// A fresh cluster's render of `json` (positions relative to `origin`
// when given, as an edited scene keeps the frame it was loaded in).
Image Fresh(const std::string& json, int nodes, std::optional<Vec3> origin = std::nullopt) {
  auto scene = ParseScene(json, AsIs());
  EXPECT_TRUE(scene.ok()) << scene.status();
  RenderOptions o;
  o.nodes = nodes;
  o.threads = 2;
  o.origin = origin;
  auto r = RenderFrame(*std::move(scene), o);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? r->image : Image();
}

bool SameBits(const Image& a, const Image& b) {
  return a.width == b.width && a.height == b.height && a.pixels == b.pixels;
}

absl::Status TreeHolds(Coordinator& c) {
  auto slots = c.InspectSlots();
  if (!slots.ok()) return slots.status();
  return CheckTreeInvariants(*slots, c.element_count(), c.CopiesRevision());
}

// Thousands of seeded operations over three trees: after every edit file
// the tree keeps every rule and holds each element once, and the
// cluster's image equals a fresh render of the edited scene file, bit for
// bit (fewer edits under a sanitizer, whose runs are 3-10 times slower:
// the release run covers the depth, a sanitizer run the memory and races).
TEST(LiveEdits, SeededSequencesMatchFreshRendersAndKeepEveryInvariant) {
  int operations = 0;
  for (const auto& [seed, nodes, capacity] :
       std::vector<std::tuple<uint32_t, int, uint64_t>>{{1, 7, 6}, {2, 15, 3}, {3, 4, 10}}) {
    SCOPED_TRACE(absl::StrCat("seed ", seed, ", ", nodes, " nodes, capacity ", capacity));
    ScratchDir dir;
    EditSequence seq(seed, 40, /*camera_ops=*/false);
    auto cluster = Loaded(dir, seq.scene_json(), nodes, capacity);
    Coordinator& c = cluster->coordinator();
    uint64_t transfers = 0;
    for (int i = 1; i <= (::treeray::testing::kSanitized ? 40 : 200); ++i) {
      const std::string edits = seq.Next(8);
      auto summary = c.Edit(edits, {});
      ASSERT_TRUE(summary.ok()) << summary.status() << "\n" << edits;
      ASSERT_FALSE(summary->replaced()) << summary->why_replaced();
      transfers += summary->transfers();
      ASSERT_TRUE(TreeHolds(c).ok()) << TreeHolds(c) << " after edit " << i << ": " << edits;
      auto fresh = ParseScene(seq.scene_json(), AsIs());
      ASSERT_TRUE(fresh.ok());
      ASSERT_EQ(c.element_count(), fresh->elements.size()) << "after edit " << i;
      auto live = cluster->Render();
      ASSERT_TRUE(live.ok()) << live.status();
      // One slot is the cheapest fresh render, and layouts agree bit for
      // bit; every 25th edit, the edited tree's own layout too.
      ASSERT_TRUE(SameBits(live->image, Fresh(seq.scene_json(), 1))) << "after edit " << i;
      if (i % 25 == 0) {
        ASSERT_TRUE(SameBits(live->image, Fresh(seq.scene_json(), nodes))) << "after edit " << i;
      }
    }
    operations += seq.operations();
    EXPECT_GT(transfers, 0u) << "balancing moved nothing: the test does not exercise it";
  }
  if (!::treeray::testing::kSanitized) {
    EXPECT_GT(operations, 2000);
  }
}

// The camera moves too: the tree keeps the frame it was loaded in, so the
// image equals a fresh render in that frame bit for bit, and a fresh
// render of the file (its own frame) up to float rounding.
TEST(LiveEdits, CameraEditsKeepTheLoadedFrame) {
  ScratchDir dir;
  EditSequence seq(7, 30, /*camera_ops=*/true);
  const nlohmann::json first = nlohmann::json::parse(seq.scene_json());
  const Vec3 origin(first["camera"]["position"][0].get<double>(),
                    first["camera"]["position"][1].get<double>(),
                    first["camera"]["position"][2].get<double>());
  auto cluster = Loaded(dir, seq.scene_json(), 7, 6);
  for (int i = 1; i <= 60; ++i) {
    auto summary = cluster->coordinator().Edit(seq.Next(5), {});
    ASSERT_TRUE(summary.ok()) << summary.status();
    if (i % 20 != 0) continue;
    auto live = cluster->Render();
    ASSERT_TRUE(live.ok()) << live.status();
    EXPECT_TRUE(SameBits(live->image, Fresh(seq.scene_json(), 7, origin))) << "after edit " << i;
    auto diff = CompareImagesClamped(live->image, Fresh(seq.scene_json(), 7));
    ASSERT_TRUE(diff.ok());
    EXPECT_GT(diff->psnr, 40) << "after edit " << i;
  }
}

// A bad edit file fails whole, naming the operation and field, and
// changes nothing: the tree and the image are as before.
TEST(LiveEdits, ABadEditChangesNothing) {
  ScratchDir dir;
  EditSequence seq(11, 20, false);
  auto cluster = Loaded(dir, seq.scene_json(), 7, 4);
  Coordinator& c = cluster->coordinator();
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(c.Edit(seq.Next(4), {}).ok());
  auto before = cluster->Render();
  ASSERT_TRUE(before.ok());
  auto slots_before = c.InspectSlots();
  ASSERT_TRUE(slots_before.ok());
  const std::pair<std::string, std::string> bad[] = {
      {R"({"edits": [{"op": "move", "name": "s1", "translate": [1, 0, 0]}, {"op": "remove", "name": "nope"}]})",
       "edits[1].name: no object is named \"nope\""},
      {R"({"edits": [{"op": "insert", "objects": [{"type": "sphere", "center": [0, 1, 0], "radius": -1}]}]})",
       "edits[0].objects[0].radius"},
      {R"({"edits": [{"op": "move", "name": "s2", "transform": [1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}]})",
       "edits[0].transform"},
      {R"({"edits": [{"op": "insert", "objects": [{"type": "sphere", "name": "s3", "center": [0, 1, 0], "radius": 1}]}]})",
       "edits[0].objects[0].name"},
      {R"({"edits": [{"op": "spin", "name": "s3"}]})", "edits[0].op"},
      {"{not json", "edits"},
  };
  for (const auto& [edit, names] : bad) {
    auto r = c.Edit(edit, {});
    ASSERT_FALSE(r.ok()) << edit;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << r.status();
    EXPECT_NE(r.status().message().find(names), std::string::npos) << r.status();
  }
  auto slots_after = c.InspectSlots();
  ASSERT_TRUE(slots_after.ok());
  // Every field but the process's memory, which is not the slot's state.
  auto state = [](wire::NodeStatus s) {
    s.clear_resident_bytes();
    s.clear_heap_in_use_bytes();
    s.clear_heap_free_bytes();
    return s.SerializeAsString();
  };
  for (size_t k = 0; k < slots_before->size(); ++k)
    EXPECT_EQ(state((*slots_before)[k]), state((*slots_after)[k])) << "slot " << k + 1;
  auto after = cluster->Render();
  ASSERT_TRUE(after.ok());
  EXPECT_TRUE(SameBits(before->image, after->image));
}

// Moving one object of a mesh touches its elements and their slots, not
// the scene: a translation keeps ids, so no slot is renumbered, and the
// slot builds only the moved element into a BVH (common/slot_intersector.h).
TEST(LiveEdits, AMoveRebuildsOnlyTheSlotsItTouches) {
  ScratchDir dir;
  EditSequence seq(5, 200, false);
  auto cluster = Loaded(dir, seq.scene_json(), 15, 0);
  auto r = cluster->coordinator().Edit(
      R"({"edits": [{"op": "move", "name": "s17", "translate": [0.01, 0, 0]}]})", {});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->elements_removed(), 1u);
  EXPECT_EQ(r->elements_inserted(), 1u);
  EXPECT_EQ(r->slots_rebuilt(), 1u) << "a small move in place rebuilt more than its slot";
  EXPECT_EQ(r->elements_built(), 1u) << "the slot built more than the moved element";
  EXPECT_EQ(r->transfers(), 0u);
  EXPECT_TRUE(TreeHolds(cluster->coordinator()).ok());
  // Again: the slot's small BVH holds the element where it is now only.
  r = cluster->coordinator().Edit(
      R"({"edits": [{"op": "move", "name": "s17", "translate": [0.01, 0, 0]}]})", {});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->elements_built(), 1u);
  EXPECT_TRUE(TreeHolds(cluster->coordinator()).ok());
}

}  // namespace
}  // namespace treeray
