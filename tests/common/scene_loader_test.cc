#include "common/scene_loader.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;
using Json = nlohmann::json;

Json Base() {
  return Json::parse(R"({
    "image": {"width": 8, "height": 6},
    "camera": {"position": [0, 1, 5], "look_at": [0, 1, 0], "vfov_deg": 40},
    "materials": {"white": {"diffuse": [0.8, 0.8, 0.8]}},
    "lights": [{"type": "point", "position": [0, 4, 2]}],
    "objects": [
      {"type": "sphere", "center": [0, 1, 0], "radius": 1, "material": "white", "name": "ball"},
      {"type": "triangle", "vertices": [[-5, 0, -5], [5, 0, -5], [5, 0, 5]]}
    ]})");
}

absl::StatusOr<Scene> Parse(const Json& j, const std::string& dir = ".") {
  return ParseScene(j.dump(), dir);
}

// Expects `j` to be rejected with a message that starts with `path`.
void ExpectError(const Json& j, const std::string& path, const std::string& dir = ".") {
  auto s = Parse(j, dir);
  ASSERT_FALSE(s.ok()) << "accepted; expected an error at " << path;
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument) << s.status();
  EXPECT_EQ(std::string(s.status().message()).rfind(path, 0), 0u)
      << "message '" << s.status().message() << "' does not start with '" << path << "'";
}

TEST(SceneLoader, BaseSceneLoadsWithDefaults) {
  auto s = Parse(Base());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->image.width, 8);
  EXPECT_EQ(s->render.max_depth, 5);
  EXPECT_EQ(s->render.spp, 1);
  EXPECT_EQ(s->render.seed, 0u);
  EXPECT_EQ(s->render.background, Vec3(0));
  EXPECT_EQ(s->camera.up, Vec3(0, 1, 0));
  ASSERT_EQ(s->elements.size(), 2u);
  EXPECT_EQ(s->elements[0].kind, ElementKind::kSphere);  // ids in file order
  EXPECT_EQ(s->elements[1].kind, ElementKind::kTriangle);
  EXPECT_EQ(s->materials[s->elements[0].material].name, "white");
  const Material& def = s->materials[s->elements[1].material];  // no material: defaults
  EXPECT_EQ(def.diffuse, Vec3(0.8));
  EXPECT_EQ(def.shininess, 32);
  EXPECT_EQ(def.ior, 1.5);
  EXPECT_FALSE(def.fresnel);
  EXPECT_EQ(s->lights[0].color, Vec3(1));
  EXPECT_EQ(s->lights[0].falloff, Falloff::kNone);
}

TEST(SceneLoader, MinimalSceneNeedsOnlyImageAndCamera) {
  Json j = Base();
  j.erase("materials");
  j.erase("lights");
  j.erase("objects");
  auto s = Parse(j);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(s->elements.empty());
}

TEST(SceneLoader, UnknownKeysNameTheirPath) {
  Json j = Base();
  j["objects"][0]["radus"] = 1;
  ExpectError(j, "objects[0].radus: unknown field");
  j = Base();
  j["extra"] = 1;
  ExpectError(j, "extra: unknown field");
  j = Base();
  j["materials"]["white"]["glossy"] = 1;
  ExpectError(j, "materials.white.glossy: unknown field");
  j = Base();
  j["render"] = {{"sp", 4}};
  ExpectError(j, "render.sp: unknown field");
  j = Base();
  j["lights"][0]["samples"] = 4;  // only quad lights have samples
  ExpectError(j, "lights[0].samples: unknown field");
}

TEST(SceneLoader, DuplicateKeyIsAnError) {
  std::string text = Base().dump();
  text.replace(text.find("\"width\":8"), 9, "\"width\":8,\"width\":9");
  auto s = ParseScene(text, ".");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("image.width"), std::string::npos) << s.status();
  text = Base().dump();
  text.replace(text.find("\"radius\":1"), 10, "\"radius\":1,\"radius\":2");
  s = ParseScene(text, ".");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("objects[0].radius"), std::string::npos) << s.status();
}

TEST(SceneLoader, MalformedJsonIsAnError) {
  auto s = ParseScene("{\"image\": {", ".");
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("malformed JSON"), std::string::npos);
}

TEST(SceneLoader, WrongTypes) {
  Json j = Base();
  j["image"]["width"] = "8";
  ExpectError(j, "image.width: expected a number");
  j = Base();
  j["camera"]["position"] = {0, 1};
  ExpectError(j, "camera.position: expected an array of 3 numbers");
  j = Base();
  j["objects"][0]["name"] = 3;
  ExpectError(j, "objects[0].name: expected a string");
  j = Base();
  j["materials"]["white"]["fresnel"] = 1;
  ExpectError(j, "materials.white.fresnel: expected true or false");
  j = Base();
  j["objects"] = Json::object();
  ExpectError(j, "objects: expected an array");
  j = Base();
  j["lights"][0]["position"][1] = "up";
  ExpectError(j, "lights[0].position[1]: expected a number");
}

TEST(SceneLoader, NonFiniteNumbersAreErrors) {
  std::string text = Base().dump();
  text.replace(text.find("\"radius\":1"), 10, "\"radius\":1e999");
  auto s = ParseScene(text, ".");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(std::string(s.status().message()).rfind("objects[0].radius: number is not finite", 0),
            0u)
      << s.status();
}

TEST(SceneLoader, CountsMustBeIntegral) {
  Json j = Base();
  j["image"]["width"] = 8.5;
  ExpectError(j, "image.width: must be an integer");
  j = Base();
  j["render"] = {{"spp", 2.5}};
  ExpectError(j, "render.spp: must be an integer");
  j = Base();
  j["render"] = {{"seed", 0.5}};
  ExpectError(j, "render.seed: must be an integer");
  j = Base();
  j["render"] = {{"max_depth", 1.5}};
  ExpectError(j, "render.max_depth: must be an integer");
  j = Base();
  j["lights"][0] = Json::parse(R"({"type": "quad", "corner": [0,3,0], "edge1": [1,0,0],
                                   "edge2": [0,0,1], "samples": 4.5})");
  ExpectError(j, "lights[0].samples: must be an integer");
}

TEST(SceneLoader, RangesOfCounts) {
  struct Case {
    const char* section;
    const char* key;
    double value;
    const char* path;
  };
  for (const Case& c : std::vector<Case>{{"image", "width", 0, "image.width"},
                                         {"image", "height", 16385, "image.height"},
                                         {"render", "spp", 0, "render.spp"},
                                         {"render", "spp", 65537, "render.spp"},
                                         {"render", "max_depth", 65, "render.max_depth"},
                                         {"render", "max_depth", -1, "render.max_depth"},
                                         {"render", "seed", -1, "render.seed"},
                                         {"render", "seed", 4294967296.0, "render.seed"}}) {
    Json j = Base();
    j[c.section][c.key] = c.value;
    ExpectError(j, std::string(c.path) + ": out of range");
  }
  Json j = Base();
  j["render"] = {{"seed", 4294967295.0}, {"max_depth", 64}, {"spp", 65536}};
  auto s = Parse(j);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->render.seed, 4294967295u);
}

TEST(SceneLoader, QuadSamplesRange) {
  Json j = Base();
  j["lights"][0] = Json::parse(R"({"type": "quad", "corner": [0,3,0], "edge1": [1,0,0],
                                   "edge2": [0,0,1], "samples": 4097})");
  ExpectError(j, "lights[0].samples: out of range");
  j["lights"][0]["samples"] = 0;
  ExpectError(j, "lights[0].samples: out of range");
}

TEST(SceneLoader, NegativeColourComponentsAreErrors) {
  Json j = Base();
  j["materials"]["white"]["specular"] = {0.1, -0.1, 0};
  ExpectError(j, "materials.white.specular[1]: colour components must be >= 0");
  j = Base();
  j["lights"][0]["color"] = {-1, 0, 0};
  ExpectError(j, "lights[0].color[0]");
  j = Base();
  j["render"] = {{"background", {0, 0, -0.5}}};
  ExpectError(j, "render.background[2]");
  j = Base();
  j["render"] = {{"ambient", {-0.1, 0, 0}}};
  ExpectError(j, "render.ambient[0]");
  j = Base();
  j["materials"]["white"]["emission"] = {0, -1, 0};
  ExpectError(j, "materials.white.emission[1]");
}

TEST(SceneLoader, RequiredFields) {
  Json j = Base();
  j.erase("image");
  ExpectError(j, "image: required field missing");
  j = Base();
  j.erase("camera");
  ExpectError(j, "camera: required field missing");
  j = Base();
  j["camera"].erase("vfov_deg");
  ExpectError(j, "camera.vfov_deg: required field missing");
  j = Base();
  j["objects"][0].erase("radius");
  ExpectError(j, "objects[0].radius: required field missing");
  j = Base();
  j["lights"][0].erase("type");
  ExpectError(j, "lights[0].type: required field missing");
}

TEST(SceneLoader, CameraRules) {
  Json j = Base();
  j["camera"]["look_at"] = j["camera"]["position"];
  ExpectError(j, "camera.look_at: must differ");
  j = Base();
  j["camera"]["up"] = {0, 0, -3};  // parallel to the view direction
  ExpectError(j, "camera.up: must not be parallel");
  for (double fov : {0.0, 180.0, -10.0}) {
    j = Base();
    j["camera"]["vfov_deg"] = fov;
    ExpectError(j, "camera.vfov_deg: out of range");
  }
}

TEST(SceneLoader, MaterialRules) {
  Json j = Base();
  j["objects"][0]["material"] = "chrome";
  ExpectError(j, "objects[0].material: no material named 'chrome'");
  j = Base();
  j["materials"]["white"]["shininess"] = -1;
  ExpectError(j, "materials.white.shininess: must be >= 0");
  j = Base();
  j["materials"]["white"]["ior"] = 0;
  ExpectError(j, "materials.white.ior: must be > 0");
  j = Base();
  j["materials"]["unused"] = Json::object();  // allowed
  EXPECT_TRUE(Parse(j).ok());
  j = Base();
  j["render"] = {{"min_weight", -0.1}};
  ExpectError(j, "render.min_weight: must be >= 0");
}

TEST(SceneLoader, LightRules) {
  Json j = Base();
  j["lights"][0]["type"] = "spot";
  ExpectError(j, "lights[0].type: unknown light type");
  j = Base();
  j["lights"][0] = {{"type", "directional"}, {"direction", {0, -1, 0}}, {"falloff", "none"}};
  ExpectError(j, "lights[0].falloff: unknown field");
  j["lights"][0].erase("falloff");
  j["lights"][0]["direction"] = {0, 0, 0};
  ExpectError(j, "lights[0].direction: must be non-zero");
  j = Base();
  j["lights"][0]["falloff"] = "linear";
  ExpectError(j, "lights[0].falloff: unknown falloff");
  j = Base();
  j["lights"][0] =
      Json::parse(R"({"type": "quad", "corner": [0,3,0], "edge1": [1,0,0], "edge2": [2,0,0]})");
  ExpectError(j, "lights[0].edge2: edge1 x edge2 must be non-zero");
  j["lights"][0]["edge2"] = {0, 0, 1};
  auto s = Parse(j);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->lights[0].samples, 16);
  EXPECT_EQ(s->lights[0].color, Vec3(1));
}

TEST(SceneLoader, ObjectRules) {
  Json j = Base();
  j["objects"][0]["radius"] = 0;
  ExpectError(j, "objects[0].radius: must be > 0");
  j = Base();
  j["objects"][1] = Json::parse(R"({"type": "box", "min": [0,0,0], "max": [1,0,1]})");
  ExpectError(j, "objects[1].min[1]: min must be < max");
  j = Base();
  j["objects"][1] = {{"type", "sphere"}, {"center", {0, 0, 0}}, {"radius", 1}, {"name", "ball"}};
  ExpectError(j, "objects[1].name: name 'ball' already used by objects[0]");
  j = Base();
  j["objects"][1]["type"] = "cone";
  ExpectError(j, "objects[1].type: unknown object type");
  j = Base();
  j["objects"][1]["normals"] = {{0, 1, 0}, {0, 1, 0}};
  ExpectError(j, "objects[1].normals: expected an array of 3 vectors");
}

TEST(SceneLoader, DegenerateTrianglesAreDroppedAndCounted) {
  Json j = Base();
  j["objects"].push_back(
      Json::parse(R"({"type": "triangle", "vertices": [[0,0,0],[1,1,1],[2,2,2]]})"));
  j["objects"].push_back(
      Json::parse(R"({"type": "triangle", "vertices": [[0,0,0],[0,0,0],[0,1,0]]})"));
  j["objects"].push_back(Json::parse(R"({"type": "sphere", "center": [0,0,0], "radius": 0.5})"));
  // A thin but valid sliver stays.
  j["objects"].push_back(
      Json::parse(R"({"type": "triangle", "vertices": [[0,0,0],[1,0,0],[0.5,1e-5,0]]})"));
  auto s = Parse(j);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->DegenerateDropped(), 2u);
  ASSERT_EQ(s->elements.size(), 4u);
  EXPECT_EQ(s->elements[2].kind, ElementKind::kSphere);  // dropped ones take no id
  EXPECT_EQ(s->elements[3].kind, ElementKind::kTriangle);
}

class MeshSceneTest : public ::testing::Test {
 protected:
  Json WithMesh(const std::string& file) {
    Json j = Base();
    j["objects"].push_back({{"type", "mesh"}, {"file", file}, {"material", "white"}});
    return j;
  }
  ScratchDir dir_;
};

TEST_F(MeshSceneTest, MissingMeshFileNamesPath) {
  auto s = Parse(WithMesh("meshes/none.ply"), dir_.path());
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(std::string(s.status().message()).rfind("objects[2].file: mesh file not found", 0), 0u)
      << s.status();
}

TEST_F(MeshSceneTest, UnsupportedExtension) {
  dir_.Write("m.stl", "solid x\n");
  ExpectError(WithMesh("m.stl"), "objects[2].file: ", dir_.path());
}

TEST_F(MeshSceneTest, MalformedMeshNamesFileAndFace) {
  dir_.Write("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 5\n");
  auto s = Parse(WithMesh("bad.obj"), dir_.path());
  ASSERT_FALSE(s.ok());
  const std::string msg(s.status().message());
  EXPECT_EQ(msg.rfind("objects[2].file: ", 0), 0u) << msg;
  EXPECT_NE(msg.find("bad.obj"), std::string::npos) << msg;
  EXPECT_NE(msg.find("face 2"), std::string::npos) << msg;
}

TEST_F(MeshSceneTest, TransformRules) {
  dir_.Write("t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  Json j = WithMesh("t.obj");
  j["objects"][2]["transform"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  ExpectError(j, "objects[2].transform: expected an array of 16 numbers", dir_.path());
  j["objects"][2]["transform"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 1, 1};
  ExpectError(j, "objects[2].transform: last row must be [0, 0, 0, 1]", dir_.path());
  j["objects"][2]["transform"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
  ExpectError(j, "objects[2].transform: determinant must be non-zero", dir_.path());
  // A mirroring transform keeps the outside: the normal is flipped.
  j["objects"][2]["transform"] = {-2, 0, 0, 10, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  auto s = Parse(j, dir_.path());
  ASSERT_TRUE(s.ok()) << s.status();
  const Element& e = s->elements.back();
  EXPECT_TRUE(e.flip_normal);
  EXPECT_EQ(e.v[1], Vec3(8, 0, 0));  // row-major: x' = -2x + 10
}

TEST_F(MeshSceneTest, SmoothNormalsUseInverseTranspose) {
  dir_.Write("n.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 1 1 0\nf 1//1 2//1 3//1\n");
  Json j = WithMesh("n.obj");
  j["objects"][2]["transform"] = {2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  auto s = Parse(j, dir_.path());
  ASSERT_TRUE(s.ok()) << s.status();
  const Element& e = s->elements.back();
  ASSERT_TRUE(e.smooth);
  // (1,1,0) under inverse transpose of diag(2,1,1) -> (0.5,1,0), normalised.
  EXPECT_NEAR(e.n[0].x, 0.5 / std::sqrt(1.25), 1e-12);
  EXPECT_NEAR(e.n[0].y, 1 / std::sqrt(1.25), 1e-12);
}

TEST(SceneLoader, ProjectScenesLoadWithDocumentedElementCounts) {
  const std::vector<std::pair<std::string, size_t>> scenes = {
      {"cornell.json", 14},         {"cornell-obj.json", 36},    {"bunny.json", 69453},
      {"spheres.json", 258},        {"spot.json", 5859},         {"suzanne.json", 1947},
      {"stiff-base.json", 3857},    {"stiff-far.json", 3857},    {"stiff-tiny.json", 3857},
      {"stiff-grazing.json", 1243}, {"stiff-samebox.json", 203}, {"stiff-degenerate.json", 10}};
  for (const auto& [name, count] : scenes) {
    auto s = LoadSceneFile(::treeray::testing::ScenePath(name));
    ASSERT_TRUE(s.ok()) << name << ": " << s.status();
    EXPECT_EQ(s->elements.size(), count) << name;
  }
  auto d = LoadSceneFile(::treeray::testing::ScenePath("stiff-degenerate.json"));
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->DegenerateDropped(), 4u);
}

}  // namespace
}  // namespace treeray

namespace treeray {
namespace {

// What a remote render uploads: each mesh object's file once, in order,
// read from a stream without building the scene; nothing else counts.
TEST(SceneMeshFiles, ListsEachMeshFileOnceInOrder) {
  const std::string json = R"({"image": {"width": 4, "height": 4, "file": "not-a-mesh.ply"},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1]},
    "objects": [
      {"type": "mesh", "file": "b.ply", "transform": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]},
      {"file": "a.obj", "name": "x", "type": "mesh"},
      {"type": "sphere", "center": [0, 0, -3], "radius": 1, "file": "ignored.ply"},
      {"type": "mesh", "file": "b.ply"},
      {"type": "triangle", "vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}
    ]})";
  std::istringstream in(json);
  auto files = SceneMeshFiles(in);
  ASSERT_TRUE(files.ok()) << files.status();
  EXPECT_EQ(*files, (std::vector<std::string>{"b.ply", "a.obj"}));
  std::istringstream bad("{\"objects\": [");
  EXPECT_FALSE(SceneMeshFiles(bad).ok());
}

// What an upload checks before it parses anything: every mesh object's
// name with the JSON path an error names, stray values counted as objects.
TEST(SceneMeshReferences, NamesEachMeshObjectsJsonPath) {
  const std::string json = R"({"objects": [
      {"type": "mesh", "file": "b.ply"},
      7,
      [1, 2],
      {"type": "sphere", "file": "ignored.ply", "center": [0, 0, 0], "radius": 1},
      {"file": "/etc/x.ply", "type": "mesh", "transform": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]},
      {"type": "mesh", "file": "b.ply"}]})";
  std::istringstream in(json);
  auto refs = SceneMeshReferences(in);
  ASSERT_TRUE(refs.ok()) << refs.status();
  ASSERT_EQ(refs->size(), 3u);
  EXPECT_EQ((*refs)[0].file, "b.ply");
  EXPECT_EQ((*refs)[0].json_path, "objects[0].file");
  EXPECT_EQ((*refs)[1].file, "/etc/x.ply");
  EXPECT_EQ((*refs)[1].json_path, "objects[4].file");
  EXPECT_EQ((*refs)[2].json_path, "objects[5].file");
}

}  // namespace
}  // namespace treeray

namespace treeray {
namespace {

// Objects are read while the file is parsed when the materials come
// first, from the parsed tree otherwise: the same scene either way, and
// the same errors with their JSON paths.
TEST(SceneLoader, StreamedObjectsEqualTheParsedTreesObjects) {
  const std::string materials = R"("materials": {"red": {"diffuse": [0.8, 0.1, 0.1]}})";
  const std::string objects = R"("objects": [
      {"type": "sphere", "center": [0, 0, -3], "radius": 1, "material": "red", "name": "a"},
      {"type": "box", "min": [1, 1, -5], "max": [2, 2, -4]},
      {"type": "triangle", "vertices": [[0, 0, -2], [1, 0, -2], [0, 1, -2]], "material": "red"}])";
  const std::string head = R"({"image": {"width": 4, "height": 4},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "vfov_deg": 40}, )";
  auto streamed = ParseScene(head + materials + ", " + objects + "}", ".");
  auto tree = ParseScene(head + objects + ", " + materials + "}", ".");
  ASSERT_TRUE(streamed.ok()) << streamed.status();
  ASSERT_TRUE(tree.ok()) << tree.status();
  ASSERT_EQ(streamed->elements.size(), 3u);
  ASSERT_EQ(tree->elements.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    const Element a = streamed->elements[i], b = tree->elements[i];
    EXPECT_EQ(a.kind, b.kind);
    EXPECT_EQ(a.material, b.material);
    EXPECT_EQ(a.v, b.v);
    EXPECT_EQ(a.radius, b.radius);
  }
  EXPECT_EQ(streamed->elements[0].material, 1u);
  EXPECT_EQ(streamed->ObjectName(0), "a");
  for (const std::string& order : {materials + ", " + objects, objects + ", " + materials}) {
    std::string bad = head + order + "}";
    bad.replace(bad.find("\"radius\": 1"), 11, "\"radius\": -1");
    auto r = ParseScene(bad, ".");
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("objects[0].radius"), std::string::npos) << r.status();
    std::string unknown = head + order + "}";
    unknown.replace(unknown.find("\"material\": \"red\", \"name\""), 17, "\"material\": \"blue\"");
    r = ParseScene(unknown, ".");
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("objects[0].material"), std::string::npos) << r.status();
  }
}

}  // namespace
}  // namespace treeray
