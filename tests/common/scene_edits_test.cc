#include "common/scene_edits.h"

#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;
using Json = nlohmann::json;

constexpr const char* kScene = R"({
  "image": {"width": 16, "height": 12},
  "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
  "materials": {"red": {"diffuse": [0.8, 0.1, 0.1]}},
  "lights": [{"type": "point", "position": [0, 5, 5]}],
  "objects": [
    {"type": "sphere", "name": "ball", "center": [0, 0, 0], "radius": 1, "material": "red"},
    {"type": "box", "name": "crate", "min": [-3, -1, -1], "max": [-2, 0, 0]},
    {"type": "triangle", "name": "tri", "vertices": [[1, 0, 0], [2, 0, 0], [1, 1, 0]],
     "normals": [[0, 0, 1], [0, 0, 1], [0, 0, 1]]},
    {"type": "sphere", "center": [0, -101, 0], "radius": 100}
  ]
})";

MeshResolver NoMeshes() {
  return [](const std::string& file) { return file; };
}

absl::StatusOr<EditedScene> Edit(const std::string& edits, const std::string& scene = kScene) {
  return ApplyEdits(scene, edits, NoMeshes());
}

Json ObjectNamed(const Json& scene, const std::string& name) {
  for (const Json& o : scene["objects"])
    if (o.value("name", "") == name) return o;
  return Json();
}

TEST(SceneEdits, EveryOperationAppliesInOrderAndTheResultLoads) {
  auto e = Edit(R"({"edits": [
    {"op": "insert", "objects": [{"type": "sphere", "name": "moon", "center": [3, 3, 0], "radius": 0.5}]},
    {"op": "move", "name": "ball", "translate": [1, 2, 3]},
    {"op": "remove", "name": "crate"},
    {"op": "move", "name": "moon", "translate": [-3, 0, 0]},
    {"op": "camera", "camera": {"position": [0, 1, 9], "look_at": [0, 0, 0], "vfov_deg": 30}},
    {"op": "lights", "lights": [{"type": "directional", "direction": [0, -1, 0]}]}
  ]})");
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(e->operations, 6);
  EXPECT_EQ(e->objects_changed, 4);
  const Json s = Json::parse(e->json);
  ASSERT_EQ(s["objects"].size(), 4u);
  // Kept objects stay in their order (element ids follow it); inserted go last.
  EXPECT_EQ(s["objects"][0]["name"], "ball");
  EXPECT_EQ(s["objects"][1]["name"], "tri");
  EXPECT_EQ(s["objects"][3]["name"], "moon");
  EXPECT_EQ(ObjectNamed(s, "ball")["center"], Json::parse("[1.0, 2.0, 3.0]"));
  EXPECT_EQ(ObjectNamed(s, "moon")["center"], Json::parse("[0.0, 3.0, 0.0]"));
  EXPECT_TRUE(ObjectNamed(s, "crate").is_null());
  EXPECT_EQ(s["camera"]["vfov_deg"], 30);
  EXPECT_EQ(s["lights"][0]["type"], "directional");
  auto loaded = ParseScene(e->json, NoMeshes());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->objects.size(), 4u);
  EXPECT_DOUBLE_EQ(loaded->camera.vfov_deg, 30);
}

TEST(SceneEdits, AMoveKeepsEachKindOfObject) {
  // A quarter turn about z, scaled by 2, then shifted by (1, 0, 0).
  auto e = Edit(R"({"edits": [
    {"op": "move", "name": "ball", "transform": [0,-2,0,1, 2,0,0,0, 0,0,2,0, 0,0,0,1]},
    {"op": "move", "name": "tri",  "transform": [0,-2,0,1, 2,0,0,0, 0,0,2,0, 0,0,0,1]},
    {"op": "move", "name": "crate", "transform": [2,0,0,1, 0,3,0,0, 0,0,1,0, 0,0,0,1]}
  ]})");
  ASSERT_TRUE(e.ok()) << e.status();
  const Json s = Json::parse(e->json);
  const Json ball = ObjectNamed(s, "ball");
  EXPECT_EQ(ball["center"], Json::parse("[1.0, 0.0, 0.0]"));
  EXPECT_DOUBLE_EQ(ball["radius"].get<double>(), 2.0);
  const Json tri = ObjectNamed(s, "tri");
  EXPECT_EQ(tri["vertices"][1],
            Json::parse("[1.0, 4.0, 0.0]"));  // (2, 0, 0) turned, scaled, shifted
  // Normals by the inverse transpose (up to length): still +z.
  const Json n = tri["normals"][0];
  EXPECT_EQ(n[0].get<double>(), 0.0);
  EXPECT_EQ(n[1].get<double>(), 0.0);
  EXPECT_GT(n[2].get<double>(), 0.0);
  // A shear along x by y keeps the plane y = 0, so its normal (0, 1, 0)
  // stays; the inverse (not its transpose) would tip it.
  auto sheared =
      Edit(R"({"edits": [{"op": "insert", "objects": [{"type": "triangle", "name": "floor",
      "vertices": [[0, 0, 0], [0, 0, 1], [1, 0, 0]], "normals": [[0, 1, 0], [0, 1, 0], [0, 1, 0]]}]},
    {"op": "move", "name": "floor", "transform": [1,1,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]}]})");
  ASSERT_TRUE(sheared.ok()) << sheared.status();
  const Json fn = ObjectNamed(Json::parse(sheared->json), "floor")["normals"][2];
  EXPECT_EQ(fn[0].get<double>(), 0.0);
  EXPECT_GT(fn[1].get<double>(), 0.0);
  EXPECT_EQ(fn[2].get<double>(), 0.0);
  const Json crate = ObjectNamed(s, "crate");
  EXPECT_EQ(crate["min"], Json::parse("[-5.0, -3.0, -1.0]"));
  EXPECT_EQ(crate["max"], Json::parse("[-3.0, 0.0, 0.0]"));
}

TEST(SceneEdits, AMeshMoveComposesItsTransform) {
  const std::string scene = R"({"image": {"width": 4, "height": 4},
    "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
    "objects": [{"type": "mesh", "name": "m", "file": "tri.obj", "transform": [1,0,0,0, 0,1,0,5, 0,0,1,0, 0,0,0,1]}]})";
  ScratchDir dir;
  dir.Write("tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const MeshResolver in_dir = [&](const std::string& f) { return dir.path() + "/" + f; };
  auto e = ApplyEdits(scene, R"({"edits": [{"op": "move", "name": "m", "translate": [2, 0, 0]}]})",
                      in_dir);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(Json::parse(e->json)["objects"][0]["transform"],
            Json::parse("[1.0,0.0,0.0,2.0, 0.0,1.0,0.0,5.0, 0.0,0.0,1.0,0.0, 0.0,0.0,0.0,1.0]"));
  // A mesh file that is not there fails the move, naming the operation.
  auto missing = ApplyEdits(
      scene, R"({"edits": [{"op": "insert", "objects": [{"type": "mesh", "file": "nope.obj"}]}]})",
      in_dir);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().message().substr(0, 9), "edits[0].") << missing.status();
}

// A bad operation fails the whole file, naming the operation and its
// field; nothing before it is kept (there is no partial result).
TEST(SceneEdits, BadEditsFailWholeNamingTheOperationAndField) {
  const struct {
    const char* edits;
    const char* starts;
  } cases[] = {
      {R"({"edits": [{"op": "remove", "name": "ball"}, {"op": "remove", "name": "nope"}]})",
       "edits[1].name: no object is named \"nope\""},
      {R"({"edits": [{"op": "insert", "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": -1}]}]})",
       "edits[0].objects[0].radius: "},
      {R"({"edits": [{"op": "insert", "objects": [{"type": "sphere", "name": "tri", "center": [0, 0, 0], "radius": 1}]}]})",
       "edits[0].objects[0].name: \"tri\" is already"},
      {R"({"edits": [{"op": "insert", "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 1, "material": "gold"}]}]})",
       "edits[0].objects[0].material"},
      {R"({"edits": [{"op": "move", "name": "ball", "transform": [1,0,0,0, 0,2,0,0, 0,0,1,0, 0,0,0,1]}]})",
       "edits[0].transform: a sphere moves only by"},
      {R"({"edits": [{"op": "move", "name": "crate", "transform": [0,-1,0,0, 1,0,0,0, 0,0,1,0, 0,0,0,1]}]})",
       "edits[0].transform: an axis-aligned box"},
      {R"({"edits": [{"op": "move", "name": "tri", "transform": [1,0,0,0, 0,1,0,0, 0,0,0,0, 0,0,0,1]}]})",
       "edits[0].transform: the matrix is singular"},
      {R"({"edits": [{"op": "move", "name": "tri", "translate": [1, 2]}]})",
       "edits[0].translate: expected 3 numbers"},
      {R"({"edits": [{"op": "move", "name": "tri"}]})", "edits[0]: give exactly one of"},
      {R"({"edits": [{"op": "camera", "camera": {"position": [0, 0, 0], "look_at": [0, 0, 0], "vfov_deg": 40}}]})",
       "edits[0].camera.look_at: "},
      {R"({"edits": [{"op": "lights", "lights": [{"type": "laser"}]}]})", "edits[0].lights[0]"},
      {R"({"edits": [{"op": "explode"}]})", "edits[0].op: unknown operation \"explode\""},
      {R"({"edits": [{"op": "remove", "name": "ball", "radius": 2}]})",
       "edits[0].radius: unknown key"},
      {R"({"edits": [{"op": "insert", "objects": []}]})",
       "edits[0].objects: expected a non-empty array"},
      {R"({"edits": {}})", "edits: expected an array"},
      {R"({"edit": []})", "edits file.edit: unknown key"},
      {R"([1, 2)", "edits: malformed JSON"},
  };
  for (const auto& c : cases) {
    auto e = Edit(c.edits);
    ASSERT_FALSE(e.ok()) << c.edits;
    EXPECT_EQ(e.status().code(), absl::StatusCode::kInvalidArgument) << e.status();
    EXPECT_EQ(std::string(e.status().message()).substr(0, std::string(c.starts).size()), c.starts)
        << "got: " << e.status().message();
  }
}

// A seeded sequence of random moves and removes and re-inserts: every
// step's result loads, and objects are neither lost nor doubled.
// A model brings materials of its own, whose ids the models after it
// follow: an edit may not insert, remove or move one (README, "Models"),
// and says so naming the operation.
TEST(SceneEdits, ModelsAreNeitherInsertedRemovedNorMovedByAnEdit) {
  Json scene = Json::parse(kScene);
  scene["objects"].push_back({{"type", "gltf"}, {"file", "m.glb"}, {"name", "model"}});
  const std::string text = scene.dump();
  auto insert = Edit(R"({"edits": [{"op": "move", "name": "ball", "translate": [1, 0, 0]},
      {"op": "insert", "objects": [{"type": "obj", "file": "x.obj"}]}]})",
                     text);
  ASSERT_FALSE(insert.ok());
  EXPECT_NE(insert.status().message().find("edits[1].objects[0].type: a gltf or obj model cannot "
                                           "be inserted"),
            std::string::npos)
      << insert.status();
  auto remove = Edit(R"({"edits": [{"op": "remove", "name": "model"}]})", text);
  ASSERT_FALSE(remove.ok());
  EXPECT_NE(remove.status().message().find("edits[0].name: a gltf or obj model cannot be removed"),
            std::string::npos)
      << remove.status();
  auto move = Edit(R"({"edits": [{"op": "move", "name": "model", "translate": [1, 0, 0]}]})", text);
  ASSERT_FALSE(move.ok());
  EXPECT_NE(move.status().message().find("cannot be moved"), std::string::npos) << move.status();
}

TEST(SceneEdits, RandomSequencesKeepEveryObjectOnce) {
  Json scene = Json::parse(kScene);
  scene["objects"] = Json::array();
  for (int i = 0; i < 40; ++i)
    scene["objects"].push_back({{"type", "sphere"},
                                {"name", absl::StrCat("s", i)},
                                {"center", {i, 0, 0}},
                                {"radius", 0.25}});
  std::string current = scene.dump();
  uint32_t rng = 12345;
  auto next = [&] { return rng = rng * 1664525u + 1013904223u; };
  std::vector<bool> present(40, true);
  for (int step = 0; step < 60; ++step) {
    Json ops = Json::array();
    for (int k = 0; k < 5; ++k) {
      const int i = static_cast<int>(next() % 40);
      const std::string name = absl::StrCat("s", i);
      if (!present[i]) {
        ops.push_back(
            {{"op", "insert"},
             {"objects",
              {{{"type", "sphere"}, {"name", name}, {"center", {i, 1, 0}}, {"radius", 0.25}}}}});
        present[i] = true;
      } else if (next() % 3 == 0) {
        ops.push_back({{"op", "remove"}, {"name", name}});
        present[i] = false;
      } else {
        ops.push_back(
            {{"op", "move"}, {"name", name}, {"translate", {0.5, -0.25, (next() % 7) * 0.125}}});
      }
    }
    auto e = Edit(Json{{"edits", ops}}.dump(), current);
    ASSERT_TRUE(e.ok()) << "step " << step << ": " << e.status();
    current = e->json;
    const Json s = Json::parse(current);
    std::vector<int> seen(40, 0);
    for (const Json& o : s["objects"]) ++seen[std::stoi(o["name"].get<std::string>().substr(1))];
    for (int i = 0; i < 40; ++i)
      ASSERT_EQ(seen[i], present[i] ? 1 : 0) << "step " << step << ", s" << i;
    ASSERT_TRUE(ParseScene(current, NoMeshes()).ok());
  }
}

}  // namespace
}  // namespace treeray
