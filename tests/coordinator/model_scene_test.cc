// Models given to `treeray render` directly (cli/model_scene.h): the file's
// camera and lights where it has them, the documented framing and default
// light where it has not, and broken files refused naming file and reason.
#include "cli/model_scene.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "common/scene_loader.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::ScenePath;
using ::treeray::testing::ScratchDir;

const std::string kModels = "/usr/share/assimp/models";

Vec3 V(const nlohmann::json& a) { return Vec3(a[0], a[1], a[2]); }

// scenes/meshes/shelf.gltf's camera node sits under "rig" (translated by
// 1.5 in y) at (0, 1.2, 6.5), pitched down by 15°, with yfov 0.7 and
// aspect 1.5; its two punctual lights become a point and a directional.
TEST(ModelScene, AModelWithACameraIsFramedAsItsFileSays) {
  auto m = ModelSceneJson(ScenePath("meshes/shelf.gltf"), 0, 0);
  ASSERT_TRUE(m.ok()) << m.status();
  const nlohmann::json j = nlohmann::json::parse(m->json);
  EXPECT_EQ(j["image"]["width"], 640);
  EXPECT_EQ(j["image"]["height"], 427);  // 640 / 1.5, rounded
  const Vec3 pos = V(j["camera"]["position"]);
  EXPECT_NEAR(pos.x, 0, 1e-12);
  EXPECT_NEAR(pos.y, 2.7, 1e-12);
  EXPECT_NEAR(pos.z, 6.5, 1e-12);
  EXPECT_NEAR(j["camera"]["vfov_deg"].get<double>(), 0.7 * 180 / M_PI, 1e-9);
  const Vec3 f = glm::normalize(V(j["camera"]["look_at"]) - pos);
  EXPECT_NEAR(f.y, -std::sin(15 * M_PI / 180), 1e-6);  // pitched 15° down
  EXPECT_NEAR(f.x, 0, 1e-9);
  ASSERT_EQ(j["lights"].size(), 2u);
  EXPECT_EQ(j["lights"][0]["type"], "point");
  EXPECT_NEAR(V(j["lights"][0]["position"]).y, 4, 1e-12);
  EXPECT_NEAR(V(j["lights"][0]["color"]).x, 15, 1e-12);  // colour × intensity
  EXPECT_EQ(j["lights"][1]["type"], "directional");
  EXPECT_LT(V(j["lights"][1]["direction"]).y, 0);
  EXPECT_FALSE(j.contains("render")) << "the file's lights come without the default ambient";
  // The width given: the height follows the file's aspect ratio.
  auto w = ModelSceneJson(ScenePath("meshes/shelf.gltf"), 300, 0);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(nlohmann::json::parse(w->json)["image"]["height"], 200);
}

// A model without a camera: looked at from +z along -z, at the distance
// where its bounding sphere fills the narrower field of view with a 10 %
// margin; every corner of its bounds then projects inside the image.
TEST(ModelScene, AModelWithoutACameraIsFramedOnItsBounds) {
  ScratchDir dir;
  // A box from (1,2,3) to (3,3,7), as OBJ.
  std::string obj;
  for (int k = 0; k < 8; ++k)
    absl::StrAppend(&obj, "v ", k & 1 ? 3 : 1, " ", k & 2 ? 3 : 2, " ", k & 4 ? 7 : 3, "\n");
  absl::StrAppend(&obj, "f 1 2 4 3\nf 5 6 8 7\nf 1 2 6 5\nf 3 4 8 7\n");
  const std::string path = dir.Write("box.obj", obj);
  for (const auto& [w, h] : {std::pair{0, 0}, std::pair{200, 400}, std::pair{800, 100}}) {
    auto m = ModelSceneJson(path, w, h);
    ASSERT_TRUE(m.ok()) << m.status();
    auto scene = ParseScene(m->json, dir.path());
    ASSERT_TRUE(scene.ok()) << scene.status();
    const CameraSpec& c = scene->camera;
    EXPECT_EQ(c.look_at, Vec3(2, 2.5, 5));
    EXPECT_EQ(c.position.x, 2);
    EXPECT_EQ(c.position.y, 2.5);
    const double radius = 0.5 * std::sqrt(4.0 + 1 + 16);
    const double a = static_cast<double>(scene->image.width) / scene->image.height;
    const double half_v = 20 * M_PI / 180, half_h = std::atan(std::tan(half_v) * a);
    EXPECT_NEAR(c.position.z - 5, 1.1 * radius / std::sin(std::min(half_v, half_h)), 1e-9);
    for (int k = 0; k < 8; ++k) {
      const Vec3 p(k & 1 ? 3 : 1, k & 2 ? 3 : 2, k & 4 ? 7 : 3);
      const Vec3 d = p - c.position;
      // Projected with the spec's camera: |x| and |y| on the image plane within 1.
      const Vec3 f = glm::normalize(c.look_at - c.position);
      const Vec3 r = glm::normalize(glm::cross(f, c.up)), u = glm::cross(r, f);
      const double t = std::tan(half_v);
      EXPECT_LT(std::abs(glm::dot(d, r) / glm::dot(d, f) / (t * a)), 1) << k;
      EXPECT_LT(std::abs(glm::dot(d, u) / glm::dot(d, f) / t), 1) << k;
    }
    // The default light and ambient.
    ASSERT_EQ(scene->lights.size(), 1u);
    EXPECT_EQ(scene->lights[0].type, Light::Type::kDirectional);
    EXPECT_EQ(scene->render.ambient, Vec3(kDefaultAmbient));
  }
}

// What the issue names: a missing buffer, an index out of range, a wrong
// accessor type, a recursive node graph, non-finite positions, an unknown
// required extension. Each exits 2 naming the file and the reason, and no
// image is written.
TEST(ModelScene, BrokenModelFilesExitTwoNamingTheFileAndWriteNothing) {
  if (!std::filesystem::exists(kModels + "/glTF2"))
    GTEST_SKIP() << "assimp-testmodels is not installed";
  ScratchDir dir;
  const std::string ext =
      dir.Write("ext.gltf",
                R"({"asset": {"version": "2.0"}, "extensionsUsed": ["EXT_meshopt_compression"],
          "extensionsRequired": ["EXT_meshopt_compression"], "nodes": []})");
  struct Case {
    std::string file, reason;
  };
  for (const Case& c : {
           Case{kModels + "/glTF2/MissingBin/BoxTextured.gltf", "missing buffer file"},
           Case{kModels + "/glTF2/IndexOutOfRange/IndexOutOfRange.gltf", "out of range"},
           Case{kModels + "/glTF2/RecursiveNodes/RecursiveNodes.gltf", "recursive"},
           Case{kModels + "/glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb",
                "non-finite coordinate"},
           Case{kModels + "/glTF2/wrongTypes/badArray.gltf", "expected a non-empty array"},
           Case{ext, "required extension EXT_meshopt_compression is not supported"},
       }) {
    SCOPED_TRACE(c.file);
    const std::string out = dir.path() + "/out.png";
    const RunResult r = RunCli(absl::StrCat("render '", c.file, "' -o ", out));
    EXPECT_EQ(r.exit_code, 2) << r.output;
    EXPECT_NE(r.output.find(c.file), std::string::npos) << r.output;
    EXPECT_NE(r.output.find(c.reason), std::string::npos) << r.output;
    EXPECT_FALSE(std::filesystem::exists(out));
  }
}

// A valid model renders, directly and as an object of a scene; what the
// file has that treeray leaves out is said.
TEST(ModelScene, ModelsRenderDirectlyAndSayWhatIsLeftOut) {
  ScratchDir dir;
  const std::string out = dir.path() + "/shelf.png";
  RunResult r = RunCli(absl::StrCat("render ", ScenePath("meshes/shelf.gltf"), " -o ", out,
                                    " --width 60 --height 40"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("60x40"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("984 elements"), std::string::npos) << r.output;
  EXPECT_TRUE(std::filesystem::exists(out));
  if (!std::filesystem::exists(kModels + "/glTF2")) return;
  // Its textures are read; its material's extension is not.
  const std::string box =
      kModels + "/glTF2/BoxTextured-glTF-pbrSpecularGlossiness/BoxTextured.gltf";
  r = RunCli(absl::StrCat("render ", box, " -o ", dir.path(), "/box.png --width 32 --height 32"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("left out: objects[0].file (BoxTextured.gltf): materials[0]: "
                          "KHR_materials_pbrSpecularGlossiness"),
            std::string::npos)
      << r.output;
  // The same said for a model that is an object of a scene file.
  const std::string scene =
      dir.Write("s.json", absl::StrCat(R"({"image": {"width": 16, "height": 16},
        "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
        "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 0.1},
                    {"type": "gltf", "file": ")",
                                       box, R"("}]})"));
  r = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(), "/s.png"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("s.json: left out: objects[1].file"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("materials[0]: KHR_materials_pbrSpecularGlossiness"), std::string::npos)
      << r.output;
}

}  // namespace
}  // namespace treeray
