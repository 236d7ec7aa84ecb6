// Live edits on real daemons: `treeray edit --coordinator` and `treeray
// animate --coordinator` against a coordinator and seven node daemons on
// 127.0.0.1, each image compared bit for bit with a fresh render of the
// edited scene file, the tree checked by `treeray status --check`.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/animation.h"
#include "common/image.h"
#include "common/scene_edits.h"
#include "common/scene_loader.h"
#include "tests/testing/edit_sequences.h"
#include "tests/testing/local_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::EditSequence;
using ::treeray::testing::kSlowdown;
using ::treeray::testing::LocalCluster;
using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::ScratchDir;

// The scenes name their mesh beside them, as a scene sent to a
// coordinator must (coordinator/upload_rules.h): the scratch folder links
// the project's meshes.
constexpr char kMeshBesideTheScene[] = "meshes/CornellBox-Original.obj";
void LinkMeshes(const ScratchDir& dir) {
  std::filesystem::create_directory_symlink(::treeray::testing::ScenePath("meshes"),
                                            dir.path() + "/meshes");
}

// A fresh embedded render of `json`, its meshes beside it in `dir`
// (positions relative to `origin` when given): compared in doubles with
// the remote image, which comes as a .f64 file (every bit kept).
Image Fresh(const ScratchDir& dir, const std::string& json,
            std::optional<Vec3> origin = std::nullopt) {
  auto scene = ParseScene(json, dir.path());
  EXPECT_TRUE(scene.ok()) << scene.status();
  RenderOptions o;
  o.nodes = 3;
  o.threads = 2;
  o.origin = origin;
  auto r = RenderFrame(*std::move(scene), o);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? r->image : Image();
}

double MaxDifference(const std::string& path, const Image& want) {
  auto got = ReadImage(path);
  EXPECT_TRUE(got.ok()) << got.status();
  if (!got.ok()) return 1e9;
  auto diff = CompareImages(*got, want, 0);
  EXPECT_TRUE(diff.ok()) << diff.status();
  return diff.ok() ? diff->max_abs : 1e9;
}

TEST(LiveEditsOnDaemons, SeededEditsMatchFreshRendersTheTreeHoldsAndASpareGetsTheEditedScene) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(7, 1).ok());
  ASSERT_TRUE(cluster.AddSpare().ok());
  ScratchDir dir;
  EditSequence seq(21, 40, /*camera_ops=*/false, kMeshBesideTheScene);
  LinkMeshes(dir);
  const std::string c = " --coordinator " + cluster.coordinator();
  const std::string scene = dir.Write("scene.json", seq.scene_json());
  RunResult r = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(), "/first.f64", c));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // Edit files go ten to a `treeray edit` call (each its own edit at the
  // coordinator); the tree is checked every 50 and the image every 100.
  const int edits = kSlowdown > 1 ? 40 : 300;
  for (int i = 10; i <= edits; i += 10) {
    std::string files;
    for (int j = i - 9; j <= i; ++j)
      absl::StrAppend(&files, " ", dir.Write(absl::StrCat("e", j, ".json"), seq.Next(6)));
    r = RunCli("edit" + files + c);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    ASSERT_EQ(r.output.find("placed again"), std::string::npos) << r.output;
    if (i % 50 == 0) {
      r = RunCli("status --check" + c);
      ASSERT_EQ(r.exit_code, 0) << r.output;
      EXPECT_NE(r.output.find("tree invariants: ok"), std::string::npos) << r.output;
    }
    if (i % 100 == 0 || i == edits) {
      const std::string out = dir.path() + "/live.f64";
      r = RunCli(absl::StrCat("render -o ", out, c));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      ASSERT_EQ(MaxDifference(out, Fresh(dir, seq.scene_json())), 0) << "after edit " << i;
      // The frame sent the edited layout's copies down: the scene is
      // small, so every slot holds a copy of every slot's set (7 * 7),
      // each equal to its source.
      r = RunCli("status --check" + c);
      ASSERT_EQ(r.exit_code, 0) << r.output;
      EXPECT_NE(r.output.find("; 49 copies checked"), std::string::npos) << r.output;
    }
  }
  std::printf("%d edit files, %d operations\n", edits, seq.operations());
  EXPECT_GT(seq.operations(), kSlowdown > 1 ? 100 : 1000);
  // A node lost now is refilled from the edited scene: the spare's image
  // equals the fresh one too.
  cluster.Kill(3);
  const std::string out = dir.path() + "/refilled.f64";
  r = RunCli(absl::StrCat("render -o ", out, c, " --wait-for-node ", 20 * kSlowdown, "s"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("refilled from spare"), std::string::npos) << r.output;
  EXPECT_EQ(MaxDifference(out, Fresh(dir, seq.scene_json())), 0);
  r = RunCli("status --check" + c);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  // A bad edit: exit 2 naming the operation; the image stays.
  r = RunCli(absl::StrCat(
      "edit ", dir.Write("bad.json", R"({"edits": [{"op": "remove", "name": "nope"}]})"), c));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("edits[0].name: no object is named \"nope\""), std::string::npos)
      << r.output;
  r = RunCli(absl::StrCat("render -o ", out, c));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(MaxDifference(out, Fresh(dir, seq.scene_json())), 0);
  EXPECT_TRUE(cluster.Stop()) << cluster.Log(0);
}

constexpr char kAnimation[] = R"({
  "frames": 10,
  "objects": {
    "s1": {"keys": [{"frame": 0}, {"frame": 9, "translate": [1.5, 0.5, -1]}]},
    "box_mesh": {"pivot": [-1.5, 0, -1], "keys": [{"frame": 2}, {"frame": 8, "rotate_deg": [0, 90, 0], "translate": [0, 0.2, 0]}]}
  },
  "camera": {"keys": [{"frame": 0, "position": [0.5, 2.5, 9]}, {"frame": 9, "position": [-1, 3, 8], "look_at": [0, 1, 0]}]}
})";

// Ten frames of an animation, through daemons and embedded: each frame
// equals a fresh render of the scene file its edits make (in the frame
// the scene was loaded in, since the camera moves), with no placement.
TEST(LiveEditsOnDaemons, AnimateTenFramesEqualsTenFreshRenders) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(7, 1).ok());
  ScratchDir dir;
  EditSequence seq(5, 20, false, kMeshBesideTheScene);
  LinkMeshes(dir);
  const std::string scene = dir.Write("scene.json", seq.scene_json());
  const std::string anim = dir.Write("anim.json", kAnimation);
  for (const std::string& where :
       {" --coordinator " + cluster.coordinator(), std::string(" --nodes 7")}) {
    SCOPED_TRACE(where);
    const std::string stats = dir.path() + "/stats.json";
    const RunResult r = RunCli(absl::StrCat("animate ", scene, " ", anim, " -o ", dir.path(),
                                            "/f%02d.f64 --stats ", stats, where));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    std::ifstream sf(stats);
    const nlohmann::json frames = nlohmann::json::parse(sf);
    ASSERT_EQ(frames.size(), 10u);
    auto animation = ParseAnimation(kAnimation);
    ASSERT_TRUE(animation.ok());
    const nlohmann::json first = nlohmann::json::parse(seq.scene_json());
    const Vec3 origin(first["camera"]["position"][0].get<double>(),
                      first["camera"]["position"][1].get<double>(),
                      first["camera"]["position"][2].get<double>());
    std::string json = seq.scene_json();
    for (int k = 0; k < 10; ++k) {
      auto edited = ApplyEdits(json, FrameEdits(*animation, k, first["camera"].dump()),
                               [&dir](const std::string& f) { return dir.path() + "/" + f; });
      ASSERT_TRUE(edited.ok()) << edited.status();
      json = edited->json;
      EXPECT_EQ(
          MaxDifference(absl::StrFormat("%s/f%02d.f64", dir.path(), k), Fresh(dir, json, origin)),
          0)
          << "frame " << k;
      EXPECT_FALSE(frames[k]["replaced"].get<bool>()) << "frame " << k;
    }
  }
  EXPECT_TRUE(cluster.Stop()) << cluster.Log(0);
}

}  // namespace
}  // namespace treeray
