#include "common/model_loader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/scene_loader.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;

// Debian's assimp-testmodels: real glTF 2.0 and OBJ files, valid and broken.
const std::string kModels = "/usr/share/assimp/models";

bool HaveTestModels() { return std::filesystem::exists(kModels + "/glTF2"); }

// Side files beside the model, by the names it gives them.
SideFileResolver Beside(const std::string& model_path) {
  const std::string dir = std::filesystem::path(model_path).parent_path().string();
  return [dir](const std::string& name) -> absl::StatusOr<std::string> {
    return (std::filesystem::path(dir) / name).string();
  };
}

absl::StatusOr<Model> Load(const std::string& path) { return LoadModel(path, Beside(path)); }

size_t Triangles(const Model& m) {
  size_t n = 0;
  for (const ModelInstance& i : m.instances) n += m.meshes[i.mesh].data.triangles.size();
  return n;
}

// A glTF of one triangle, its buffer a data URI: 3 float positions and,
// unless `indices` is empty, unsigned-short indices. `extra` is spliced
// into the top object.
std::string TriangleGltf(const std::string& nodes, const std::string& extra = "",
                         const std::string& index_type = "5123", int bad_index = -1) {
  // Positions (0,0,0) (1,0,0) (0,1,0) as floats, then indices 0 1 2.
  const std::string positions_b64 = "AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA";
  std::string indices_b64 = bad_index < 0 ? "AAABAAIAAAA=" : "AAABAAkAAAA=";  // 0 1 2 | 0 1 9
  return absl::StrCat(
      R"({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], )", nodes,
      R"(, "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
  "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 1, 1], "metallicFactor": 0, "roughnessFactor": 0.9}}],
  "accessors": [
    {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0,0,0], "max": [1,1,0]},
    {"bufferView": 1, "componentType": )",
      index_type, R"(, "count": 3, "type": "SCALAR"}],
  "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 1, "byteOffset": 0, "byteLength": 6}],
  "buffers": [{"byteLength": 36, "uri": "data:application/octet-stream;base64,)",
      positions_b64, R"("}, {"byteLength": 8, "uri": "data:application/octet-stream;base64,)",
      indices_b64, R"("}])", extra, "}");
}

TEST(ModelLoader, ATriangleGltfGivesItsTriangleAndMaterial) {
  ScratchDir dir;
  const std::string path = dir.Write("t.gltf", TriangleGltf(R"("nodes": [{"mesh": 0}])"));
  auto m = Load(path);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->instances.size(), 1u);
  ASSERT_EQ(Triangles(*m), 1u);
  const ModelMesh& mesh = m->meshes[0];
  EXPECT_EQ(mesh.data.positions[mesh.data.triangles[0].v[1]], Vec3(1, 0, 0));
  ASSERT_EQ(m->materials.size(), 1u);
  // Rough (0.9 > 0.5), not metallic: all of the base colour is diffuse.
  EXPECT_EQ(m->materials[0].diffuse, Vec3(0.5, 0.25, 1));
  EXPECT_EQ(m->materials[0].reflect, Vec3(0));
  EXPECT_EQ(m->materials[0].specular, Vec3(0));
  EXPECT_EQ(mesh.material[0], 0u);
  EXPECT_FALSE(m->camera.has_value());
}

TEST(ModelLoader, NodeTransformsComposeAndReusedMeshesAreInstances) {
  ScratchDir dir;
  // Node 0 translates by (10,0,0) and has two children naming the same
  // mesh, one scaled by 2 and one rotated 90° about z.
  const std::string path =
      dir.Write("t.gltf", TriangleGltf(R"("nodes": [{"translation": [10, 0, 0], "children": [1, 2]},
        {"mesh": 0, "scale": [2, 2, 2]},
        {"mesh": 0, "rotation": [0, 0, 0.7071067811865476, 0.7071067811865476]}])"));
  auto m = Load(path);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->instances.size(), 2u);
  EXPECT_EQ(m->meshes.size(), 1u) << "a reused mesh is read once";
  const Vec3 a = Vec3(m->instances[0].transform * glm::dvec4(1, 0, 0, 1));
  EXPECT_EQ(a, Vec3(12, 0, 0));
  const Vec3 b = Vec3(m->instances[1].transform * glm::dvec4(1, 0, 0, 1));
  EXPECT_NEAR(b.x, 10, 1e-12);
  EXPECT_NEAR(b.y, 1, 1e-12);
}

TEST(ModelLoader, BrokenGltfFilesAreRefusedWithTheirReason) {
  ScratchDir dir;
  struct Case {
    std::string name, text, reason;
  };
  const std::vector<Case> cases = {
      {"cycle.gltf", TriangleGltf(R"("nodes": [{"mesh": 0, "children": [1]}, {"children": [0]}])"),
       "recursive"},
      {"index.gltf", TriangleGltf(R"("nodes": [{"mesh": 0}])", "", "5123", 9),
       "meshes[0].primitives[0].indices: index 9 at 2 out of range (3 vertices)"},
      {"type.gltf", TriangleGltf(R"("nodes": [{"mesh": 0}])", "", "5126"), "wrong accessor type"},
      {"ext.gltf",
       TriangleGltf(
           R"("nodes": [{"mesh": 0}])",
           R"(, "extensionsUsed": ["KHR_draco_mesh_compression"], "extensionsRequired": ["KHR_draco_mesh_compression"])"),
       "required extension KHR_draco_mesh_compression is not supported"},
      {"node.gltf", TriangleGltf(R"("nodes": [{"mesh": 3}])"), "mesh 3 out of range"},
  };
  for (const Case& c : cases) {
    auto m = Load(dir.Write(c.name, c.text));
    ASSERT_FALSE(m.ok()) << c.name;
    EXPECT_NE(m.status().message().find(c.reason), std::string::npos)
        << c.name << ": " << m.status();
    EXPECT_NE(m.status().message().find(c.name), std::string::npos) << m.status();
  }
}

TEST(ModelLoader, TheTestModelsBrokenFilesAreRefusedWithTheirReason) {
  if (!HaveTestModels()) GTEST_SKIP() << "assimp-testmodels is not installed";
  struct Case {
    std::string file, reason;
  };
  const std::vector<Case> cases = {
      {"glTF2/MissingBin/BoxTextured.gltf", "missing buffer file 'BoxTextured0.bin'"},
      {"glTF2/RecursiveNodes/RecursiveNodes.gltf", "recursive"},
      {"glTF2/IndexOutOfRange/IndexOutOfRange.gltf", "out of range"},
      {"glTF2/IndexOutOfRange/AllIndicesOutOfRange.gltf", "out of range"},
      {"glTF2/BoxWithInfinites-glTF-Binary/BoxWithInfinites.glb", "non-finite"},
      {"glTF2/wrongTypes/badArray.gltf", "meshes[0].primitives: expected a non-empty array"},
      {"glTF2/SchemaFailures/sceneWrongType.gltf", "scene: expected a non-negative integer"},
  };
  for (const Case& c : cases) {
    const std::string path = absl::StrCat(kModels, "/", c.file);
    auto m = Load(path);
    ASSERT_FALSE(m.ok()) << c.file;
    EXPECT_NE(m.status().message().find(c.reason), std::string::npos)
        << c.file << ": " << m.status();
    EXPECT_NE(m.status().message().find(path), std::string::npos) << m.status();
  }
}

TEST(ModelLoader, TheTestModelsValidFilesLoad) {
  if (!HaveTestModels()) GTEST_SKIP() << "assimp-testmodels is not installed";
  for (const char* file :
       {"glTF2/BoxTextured-glTF/BoxTextured.gltf", "glTF2/BoxTextured-glTF-Binary/BoxTextured.glb",
        "glTF2/BoxTextured-glTF-Embedded/BoxTextured.gltf",
        "glTF2/2CylinderEngine-glTF-Binary/2CylinderEngine.glb", "glTF2/cameras/Cameras.gltf"}) {
    auto m = Load(absl::StrCat(kModels, "/", file));
    ASSERT_TRUE(m.ok()) << file << ": " << m.status();
    EXPECT_GT(Triangles(*m), 0u) << file;
  }
}

}  // namespace
}  // namespace treeray
