#include "common/model_loader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>
#include <string>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "common/image.h"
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

// Counts far beyond what the buffers hold are refused before anything is
// allocated (a hostile upload's 10^12 vertices would otherwise abort the
// coordinator): one that reads a buffer view, and one of zeros.
TEST(ModelLoader, HugeAccessorCountsAreRefusedBeforeAnythingIsAllocated) {
  ScratchDir dir;
  std::string huge = TriangleGltf(R"("nodes": [{"mesh": 0}])");
  const std::string count = R"("count": 3, "type": "VEC3")";
  ASSERT_NE(huge.find(count), std::string::npos);
  huge.replace(huge.find(count), count.size(), R"("count": 1000000000000, "type": "VEC3")");
  auto m = Load(dir.Write("huge.gltf", huge));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("lie beyond bufferViews[0]"), std::string::npos)
      << m.status();
  std::string zeros = huge;
  const std::string view = R"({"bufferView": 0, "componentType": 5126)";
  ASSERT_NE(zeros.find(view), std::string::npos);
  zeros.replace(zeros.find(view), view.size(), R"({"componentType": 5126)");
  m = Load(dir.Write("zeros.gltf", zeros));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("1000000000000 elements with no buffer view"),
            std::string::npos)
      << m.status();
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
      {"glTF2/draco/2CylinderEngine.gltf",
       "required extension KHR_draco_mesh_compression is not supported"},
      {"glTF/TwoBoxes/TwoBoxes.gltf", "is not supported (glTF 2.0 only)"},
      {"glTF/BoxTextured-glTF-Binary/BoxTextured.glb", "binary glTF version 1 is not supported"},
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

// One buffer of raw bytes as a data URI, and a glTF around `body` (its
// top-level fields after "asset") with that buffer.
template <typename T>
void Append(std::string& bytes, const std::vector<T>& values) {
  bytes.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
  while (bytes.size() % 4) bytes.push_back('\0');
}
std::string GltfWith(const std::string& body, const std::string& bytes) {
  return absl::StrCat(R"({"asset": {"version": "2.0"}, )", body, R"(, "buffers": [{"byteLength": )",
                      bytes.size(), R"(, "uri": "data:application/octet-stream;base64,)",
                      absl::Base64Escape(bytes), R"("}]})");
}

// Strips and fans unroll in glTF's order (triangle i of a strip is
// (i, i+1+i%2, i+2-i%2), of a fan (i+1, i+2, 0)), so that ids and
// windings follow the file.
TEST(ModelLoader, StripsAndFansUnrollInTheSpecsOrder) {
  ScratchDir dir;
  std::string bytes;
  std::vector<float> p;
  for (int i = 0; i < 5; ++i) p.insert(p.end(), {float(i), float(i % 2), 0});
  Append(bytes, p);
  const std::string body = R"("scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 5},
                               {"attributes": {"POSITION": 0}, "mode": 6},
                               {"attributes": {"POSITION": 0}, "mode": 1}]}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 5, "type": "VEC3"}],
    "bufferViews": [{"buffer": 0, "byteLength": 60}])";
  auto m = Load(dir.Write("s.gltf", GltfWith(body, bytes)));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->meshes.size(), 2u);  // the lines are left out
  const auto tri = [&](size_t mesh, size_t t) { return m->meshes[mesh].data.triangles[t].v; };
  ASSERT_EQ(m->meshes[0].data.triangles.size(), 3u);
  EXPECT_EQ(tri(0, 0), (std::array<uint32_t, 3>{0, 1, 2}));
  EXPECT_EQ(tri(0, 1), (std::array<uint32_t, 3>{1, 3, 2}));
  EXPECT_EQ(tri(0, 2), (std::array<uint32_t, 3>{2, 3, 4}));
  ASSERT_EQ(m->meshes[1].data.triangles.size(), 3u);
  EXPECT_EQ(tri(1, 0), (std::array<uint32_t, 3>{1, 2, 0}));
  EXPECT_EQ(tri(1, 2), (std::array<uint32_t, 3>{3, 4, 0}));
  ASSERT_EQ(m->dropped.size(), 1u);
  EXPECT_NE(m->dropped[0].find("meshes[0].primitives[2]: mode 1"), std::string::npos);
}

// Quantized positions (KHR_mesh_quantization: normalized shorts), an
// interleaved stride, and a sparse accessor that replaces one vertex.
TEST(ModelLoader, QuantizedInterleavedAndSparseAccessorsAreRead) {
  ScratchDir dir;
  std::string bytes;
  // 3 vertices of (x, y, z, pad) normalized int16: stride 8.
  Append(bytes, std::vector<int16_t>{0, 0, 0, 0, 32767, 0, 0, 0, 0, 32767, 0, 0});
  const size_t sparse_at = bytes.size();
  Append(bytes, std::vector<uint8_t>{2});                     // which vertex
  Append(bytes, std::vector<int16_t>{-32767, 32767, 16384});  // its new value
  const std::string body = absl::StrCat(
      R"("extensionsUsed": ["KHR_mesh_quantization"], "extensionsRequired": ["KHR_mesh_quantization"],
    "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    "accessors": [{"bufferView": 0, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC3",
                   "sparse": {"count": 1, "indices": {"bufferView": 1, "componentType": 5121},
                              "values": {"bufferView": 2}}}],
    "bufferViews": [{"buffer": 0, "byteLength": 24, "byteStride": 8},
                    {"buffer": 0, "byteOffset": )",
      sparse_at, R"(, "byteLength": 1}, {"buffer": 0, "byteOffset": )", sparse_at + 4,
      R"(, "byteLength": 6}])");
  auto m = Load(dir.Write("q.gltf", GltfWith(body, bytes)));
  ASSERT_TRUE(m.ok()) << m.status();
  const auto& pos = m->meshes[0].data.positions;
  ASSERT_EQ(pos.size(), 3u);
  EXPECT_EQ(pos[1], Vec3(1, 0, 0));
  EXPECT_EQ(pos[2], Vec3(-1, 1, 16384 / 32767.0));
}

// The README's material table for glTF.
TEST(ModelLoader, GltfMaterialsMapToTheWhittedModelByTheTable) {
  ScratchDir dir;
  const std::string materials = R"("materials": [
    {"name": "gold", "pbrMetallicRoughness": {"baseColorFactor": [1, 0.5, 0.25, 1], "metallicFactor": 1, "roughnessFactor": 0.5}},
    {"name": "glass", "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0, "roughnessFactor": 0},
     "extensions": {"KHR_materials_transmission": {"transmissionFactor": 0.75}, "KHR_materials_ior": {"ior": 1.33}}},
    {"name": "lamp", "emissiveFactor": [1, 0.5, 0], "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4}, "KHR_materials_clearcoat": {}}},
    {"name": "flat", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1]}, "extensions": {"KHR_materials_unlit": {}}},
    {"name": "bad", "pbrMetallicRoughness": {"metallicFactor": 1.5}}])";
  // The first four load; the fifth is refused naming its field.
  auto good = Load(dir.Write(
      "g.gltf",
      absl::StrCat(R"({"asset": {"version": "2.0"}, )",
                   materials.substr(0, materials.rfind(",\n    {\"name\": \"bad\"")), "]}")));
  ASSERT_TRUE(good.ok()) << good.status();
  ASSERT_EQ(good->materials.size(), 4u);
  const Material& gold = good->materials[0];
  EXPECT_EQ(gold.diffuse, Vec3(0));
  EXPECT_EQ(gold.reflect, Vec3(1, 0.5, 0.25));
  EXPECT_EQ(gold.specular, Vec3(0));
  EXPECT_EQ(gold.shininess, 2 / 0.0625 - 2);  // roughness 0.5: still smooth
  const Material& glass = good->materials[1];
  EXPECT_EQ(glass.transmit, Vec3(0.75));
  EXPECT_EQ(glass.diffuse, Vec3(0.25));
  EXPECT_TRUE(glass.fresnel);
  EXPECT_EQ(glass.ior, 1.33);
  EXPECT_EQ(glass.shininess, 10000);
  EXPECT_EQ(glass.specular, Vec3(0.04));
  const Material& lamp = good->materials[2];
  EXPECT_EQ(lamp.emission, Vec3(4, 2, 0));
  EXPECT_EQ(lamp.diffuse, Vec3(1));  // glTF's defaults: base 1, metallic 1, roughness 1 (rough)
  EXPECT_EQ(lamp.reflect, Vec3(0));
  EXPECT_EQ(good->materials[3].emission, Vec3(0.5));
  EXPECT_EQ(good->materials[3].diffuse, Vec3(0));
  ASSERT_EQ(good->dropped.size(), 1u);
  EXPECT_NE(good->dropped[0].find("materials[2]: KHR_materials_clearcoat"), std::string::npos);
  auto bad =
      Load(dir.Write("b.gltf", absl::StrCat(R"({"asset": {"version": "2.0"}, )", materials, "}")));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("materials[4].pbrMetallicRoughness.metallicFactor"),
            std::string::npos)
      << bad.status();
}

// The README's material table for MTL.
TEST(ModelLoader, MtlMaterialsMapToTheWhittedModelByTheTable) {
  MtlMaterial m;
  m.kd = Vec3(0.5);
  m.ks = Vec3(0.25);
  m.ke = Vec3(0.1);
  m.tf = Vec3(1, 0.5, 1);
  m.ns = 20;
  m.ni = 1.4;
  m.d = 0.25;
  for (int illum : {0, 1, 2, 3, 4, 5, 6, 7, 8, 9}) {
    m.illum = illum;
    const Material w = MaterialFromMtl(m);
    SCOPED_TRACE(illum);
    EXPECT_EQ(w.diffuse, Vec3(0.5));
    EXPECT_EQ(w.emission, Vec3(0.1));
    EXPECT_EQ(w.specular, illum >= 2 ? Vec3(0.25) : Vec3(0));
    EXPECT_EQ(w.reflect, illum >= 3 && illum <= 7 ? Vec3(0.25) : Vec3(0));
    const bool refracts = illum == 4 || illum == 6 || illum == 7 || illum == 9;
    EXPECT_EQ(w.transmit, refracts ? Vec3(0.75, 0.375, 0.75) : Vec3(0));
    EXPECT_EQ(w.fresnel, illum == 5 || illum == 7);
    EXPECT_EQ(w.ior, 1.4);
    EXPECT_EQ(w.shininess, 20);
  }
  m.ni = 0;  // "not set", as many exporters write it
  EXPECT_EQ(MaterialFromMtl(m).ior, 1.5);
}

// An OBJ's faces take their MTL material; a missing MTL is an error
// naming it, and one the resolver refuses is too.
TEST(ModelLoader, ObjFacesTakeTheirMtlMaterials) {
  ScratchDir dir;
  dir.Write("m.mtl",
            "newmtl red\nKd 1 0 0\nillum 1\nnewmtl shiny\nKd 0 0 1\nKs 1 1 1\nNs 50\n"
            "illum 3\n");
  const std::string obj =
      dir.Write("m.obj",
                "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nusemtl red\n"
                "f 1 2 3 4\nusemtl shiny\nf 1 3 4\n");
  auto m = Load(obj);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->materials.size(), 2u);
  const ModelMesh& mesh = m->meshes[0];
  ASSERT_EQ(mesh.material.size(), 4u);  // the quad is fanned into two
  EXPECT_EQ(mesh.material[0], kNoModelMaterial);
  EXPECT_EQ(mesh.material[1], 0u);
  EXPECT_EQ(mesh.material[2], 0u);
  EXPECT_EQ(mesh.material[3], 1u);
  EXPECT_EQ(m->materials[1].reflect, Vec3(1));
  const std::string missing =
      dir.Write("n.obj", "mtllib none.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  auto n = Load(missing);
  ASSERT_FALSE(n.ok());
  EXPECT_NE(n.status().message().find("mtllib none.mtl: material file not found"),
            std::string::npos)
      << n.status();
  auto refused = LoadModel(obj, [](const std::string& name) -> absl::StatusOr<std::string> {
    return absl::InvalidArgumentError(absl::StrCat("'", name, "' was not sent"));
  });
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("'m.mtl' was not sent"), std::string::npos)
      << refused.status();
}

// In a scene: a model's elements follow the JSON's, in node order, its
// materials come after the file's own, the object's transform applies
// after the node's, and a mirrored instance keeps its outside.
TEST(ModelLoader, AModelInASceneIsPlacedByItsObjectsTransform) {
  ScratchDir dir;
  dir.Write("t.gltf", TriangleGltf(R"("nodes": [{"children": [1, 2]}, {"mesh": 0},
      {"mesh": 0, "scale": [-1, 1, 1]}])"));
  auto scene = ::treeray::testing::SceneFromJson(
      R"({"image": {"width": 8, "height": 8}, "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
          "materials": {"red": {"diffuse": [1, 0, 0]}},
          "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1, "material": "red"},
                      {"type": "gltf", "file": "t.gltf", "name": "model",
                       "transform": [2, 0, 0, 10, 0, 2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1]}]})",
      dir.path());
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_EQ(scene->elements.size(), 3u);
  ASSERT_EQ(scene->objects.size(), 2u);
  EXPECT_EQ(scene->objects[1].first, 1u);
  EXPECT_EQ(scene->objects[1].count, 2u);
  ASSERT_EQ(scene->materials.size(), 3u);  // the default, red, then the model's one
  EXPECT_EQ(scene->materials[2].name, "t.gltf#materials[0]");
  const Element a = scene->elements[1], b = scene->elements[2];
  EXPECT_EQ(a.material, 2u);
  EXPECT_EQ(a.v[1], Vec3(12, 0, 0));  // (1,0,0) scaled by 2, moved by 10
  EXPECT_FALSE(a.flip_normal);
  EXPECT_EQ(b.v[1], Vec3(8, 0, 0));  // mirrored first
  EXPECT_TRUE(b.flip_normal);
}

// treeray's textured model (scenes/gen_textured_gltf.py): an image beside
// it, one in its buffer, one in a data URI, each with its sampler's wraps.
TEST(ModelLoader, MapsReadTheirImagesWrapsAndTextureCoordinates) {
  const std::string path = ::treeray::testing::ScenePath("meshes/tiles.gltf");
  auto m = Load(path);
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->textures.size(), 3u);
  const Texture& floor = *m->textures[m->materials[0].base_map];
  EXPECT_EQ(floor.width, 16u);
  EXPECT_EQ(floor.height, 16u);
  EXPECT_EQ(floor.wrap_u, TextureWrap::kRepeat);
  // The floor's map is moved by KHR_texture_transform; the others are not.
  EXPECT_EQ(m->materials[0].base_uv,
            UvTransform::FromOffsetRotationScale(0.125, -0.25, 0.3, 1.25, 0.75));
  EXPECT_TRUE(m->materials[1].base_uv.identity());
  EXPECT_TRUE(m->materials[2].emission_uv.identity());
  EXPECT_TRUE(m->dropped.empty()) << m->dropped[0];
  const Texture& label = *m->textures[m->materials[1].base_map];
  EXPECT_EQ(label.wrap_u, TextureWrap::kMirroredRepeat);
  EXPECT_EQ(label.wrap_v, TextureWrap::kClampToEdge);
  // The label's top-left texel is its dark border; the next one in is red.
  EXPECT_EQ(label.texels[0], 20);
  EXPECT_EQ(label.texels[3 * (16 + 1)], 220);
  EXPECT_EQ(m->materials[2].base_map, kNoTexture);
  const Texture& glow = *m->textures[m->materials[2].emission_map];
  EXPECT_EQ(glow.width, 4u);
  EXPECT_EQ(m->materials[3].base_map, kNoTexture);
  // TEXCOORD_0 read where a map needs it, and only there.
  ASSERT_EQ(m->meshes.size(), 4u);
  ASSERT_EQ(m->meshes[0].uvs.size(), 2u);               // per triangle
  EXPECT_EQ(m->meshes[0].uvs[0][1], (TexCoord{3, 3}));  // the first triangle is (0, 2, 1)
  EXPECT_TRUE(m->meshes[3].uvs.empty());
  // An upload carries the buffer and the image file, not the data URI.
  auto side = ModelSideFiles(path);
  ASSERT_TRUE(side.ok()) << side.status();
  EXPECT_EQ(*side, (std::vector<std::string>{"tiles.bin", "tiles-checker.png"}));
}

TEST(ModelLoader, AModelsTexturesJoinTheScenesAndItsTrianglesCarryTheirUvs) {
  auto scene = ::treeray::testing::SceneFromJson(
      R"({"image": {"width": 8, "height": 8}, "camera": {"position": [0, 2, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
          "objects": [{"type": "gltf", "file": "meshes/tiles.gltf"},
                      {"type": "gltf", "file": "meshes/tiles.gltf", "transform": [1, 0, 0, 9, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}]})",
      ::treeray::testing::SceneDir());
  ASSERT_TRUE(scene.ok()) << scene.status();
  // The same model placed twice shares its textures: held once.
  ASSERT_EQ(scene->textures.size(), 3u);
  const Material& second_floor = scene->materials[1 + 4];
  EXPECT_EQ(second_floor.base_map, scene->materials[1].base_map);
  const Element floor = scene->elements[0];
  ASSERT_TRUE(floor.has_uv);
  EXPECT_EQ(floor.uv[0], (TexCoord{0, 0}));
  EXPECT_EQ(floor.uv[1], (TexCoord{3, 3}));  // the file's second index is vertex 2
  bool ball_textured = false;
  for (const Element& e : scene->elements)
    if (e.material == 4) ball_textured |= e.has_uv;
  EXPECT_FALSE(ball_textured);
}

// KHR_texture_transform is read on both maps, with glTF's defaults for
// what it leaves out; its texCoord replaces the map's; a malformed one is
// refused naming its field.
TEST(ModelLoader, TextureTransformsAreReadOnEveryMap) {
  const std::string sample = kModels + "/glTF2/textureTransform/TextureTransformTest.gltf";
  if (std::filesystem::exists(sample)) {
    auto m = Load(sample);
    ASSERT_TRUE(m.ok()) << m.status();
    EXPECT_TRUE(m->dropped.empty()) << m->dropped[0];
    std::map<std::string, UvTransform> by_name;
    for (const Material& mat : m->materials) by_name[mat.name] = mat.base_uv;
    EXPECT_EQ(by_name["Offset U"], UvTransform::FromOffsetRotationScale(0.5, 0, 0, 1, 1));
    EXPECT_EQ(by_name["Rotation"],
              UvTransform::FromOffsetRotationScale(0, 0, 0.39269908169872414, 1, 1));
    EXPECT_EQ(by_name["All"], UvTransform::FromOffsetRotationScale(-0.2, -0.1, 0.3, 1.5, 1.5));
    EXPECT_TRUE(by_name["Correct"].identity());
  }
  ScratchDir dir;
  std::filesystem::copy_file(::treeray::testing::ScenePath("meshes/tiles-checker.png"),
                             dir.path() + "/c.png");
  auto with = [&](const std::string& base, const std::string& emissive) {
    return Load(dir.Write("t.gltf", absl::StrCat(R"({"asset": {"version": "2.0"},
            "materials": [{"pbrMetallicRoughness": {"baseColorTexture": )",
                                                 base, R"(}, "emissiveTexture": )", emissive, R"(}],
            "textures": [{"source": 0}], "images": [{"uri": "c.png"}]})")));
  };
  auto m = with(R"({"index": 0, "extensions": {"KHR_texture_transform": {"scale": [2, 0.5]}}})",
                R"({"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0]}}})");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->materials[0].base_uv, UvTransform::FromOffsetRotationScale(0, 0, 0, 2, 0.5));
  EXPECT_EQ(m->materials[0].emission_uv, UvTransform::FromOffsetRotationScale(0.5, 0, 0, 1, 1));
  EXPECT_EQ(m->materials[0].base_map, m->materials[0].emission_map);  // one image, held once
  // An unlit material's colour is its base colour times its map: an
  // emission map, transformed as the map says. Beside an emissive part,
  // which the map must not multiply, the map is left out and said.
  auto unlit = [&](const std::string& emissive) {
    return Load(dir.Write("u.gltf", absl::StrCat(R"({"asset": {"version": "2.0"},
            "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 1, 1],
                "baseColorTexture": {"index": 0, "extensions": {"KHR_texture_transform": {"offset": [0.5, 0]}}}},
              "extensions": {"KHR_materials_unlit": {}})",
                                                 emissive, R"(}],
            "textures": [{"source": 0}], "images": [{"uri": "c.png"}]})")));
  };
  m = unlit("");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->dropped.empty()) << m->dropped[0];
  EXPECT_EQ(m->materials[0].emission, Vec3(0.5, 0.25, 1));
  EXPECT_EQ(m->materials[0].diffuse, Vec3(0));
  EXPECT_EQ(m->materials[0].base_map, kNoTexture);
  ASSERT_NE(m->materials[0].emission_map, kNoTexture);
  EXPECT_EQ(m->materials[0].emission_uv, UvTransform::FromOffsetRotationScale(0.5, 0, 0, 1, 1));
  m = unlit(R"(, "emissiveFactor": [0.125, 0, 0])");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->materials[0].emission_map, kNoTexture);
  ASSERT_EQ(m->dropped.size(), 1u);
  EXPECT_NE(m->dropped[0].find("materials[0]: an unlit material's baseColorTexture beside"),
            std::string::npos)
      << m->dropped[0];
  m = with(
      R"({"index": 0, "extensions": {"KHR_texture_transform": {"texCoord": 1}}})",
      R"({"index": 0, "texCoord": 1, "extensions": {"KHR_texture_transform": {"texCoord": 0}}})");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->materials[0].base_map, kNoTexture);
  ASSERT_EQ(m->dropped.size(), 1u);
  EXPECT_NE(m->dropped[0].find("baseColorTexture: TEXCOORD_1"), std::string::npos) << m->dropped[0];
  EXPECT_NE(m->materials[0].emission_map, kNoTexture);
  for (const auto& [ext, field] :
       {std::pair{R"({"offset": [1, 2, 3]})", "KHR_texture_transform.offset: expected 2 numbers"},
        std::pair{R"({"scale": [1, "x"]})", "KHR_texture_transform.scale[1]: expected a finite"},
        std::pair{R"({"rotation": "x"})", "KHR_texture_transform.rotation: expected a finite"},
        std::pair{R"({"offset": [1e300, 0]})",
                  "KHR_texture_transform.offset[0]: expected a finite"},
        std::pair{R"({"texCoord": -1})", "KHR_texture_transform.texCoord: expected an integer"}}) {
    auto bad =
        with(absl::StrCat(R"({"index": 0, "extensions": {"KHR_texture_transform": )", ext, "}}"),
             R"({"index": 0})");
    ASSERT_FALSE(bad.ok()) << ext;
    EXPECT_NE(bad.status().message().find(absl::StrCat(
                  "materials[0].pbrMetallicRoughness.baseColorTexture.extensions.", field)),
              std::string::npos)
        << bad.status();
  }
}

TEST(ModelLoader, MissingAndUndecodableImagesAreRefusedNamingThem) {
  ScratchDir dir;
  const std::string src = ::treeray::testing::SceneDir() + "/meshes/";
  std::filesystem::copy_file(src + "tiles.gltf", dir.path() + "/tiles.gltf");
  std::filesystem::copy_file(src + "tiles.bin", dir.path() + "/tiles.bin");
  auto missing = Load(dir.path() + "/tiles.gltf");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("images[0]: missing image file 'tiles-checker.png'"),
            std::string::npos)
      << missing.status();
  dir.Write("tiles-checker.png", "GIF89a not a png");
  auto bad = Load(dir.path() + "/tiles.gltf");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("images[0]: not a PNG or JPEG image"), std::string::npos)
      << bad.status();
}

// An OBJ's map_Kd and map_Ke: images beside it (named with Windows
// backslashes, as exporters write), OBJ's v flipped to glTF's, and map_Kd
// tinting Kd alone.
TEST(ModelLoader, ObjMapsReadTheirImagesAndFlipV) {
  ScratchDir dir;
  std::filesystem::create_directory(dir.path() + "/tex");
  ASSERT_TRUE(WriteImage(Image(4, 2), dir.path() + "/tex/kd.png").ok());
  ASSERT_TRUE(WriteImage(Image(2, 2), dir.path() + "/tex/ke.png").ok());
  dir.Write("m.mtl",
            "newmtl a\nKd 1 0.5 0.25\nKs 0.2 0.2 0.2\nillum 3\nmap_Kd -s 1 1 1 tex\\kd.png\n"
            "newmtl b\nKe 1 1 1\nmap_Ke tex/ke.png\nmap_Kd tex\\kd.png\n");
  dir.Write("m.obj",
            "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
            "usemtl a\nf 1/1 2/2 3/3 4/4\nusemtl b\nf 1/1 3/3 4\n");
  auto m = Load(dir.path() + "/m.obj");
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->textures.size(), 2u);  // kd.png read once for both materials
  EXPECT_EQ(m->materials[0].base_map, m->materials[1].base_map);
  EXPECT_TRUE(m->materials[0].base_map_diffuse_only);
  EXPECT_EQ(m->textures[m->materials[0].base_map]->width, 4u);
  EXPECT_EQ(m->textures[m->materials[1].emission_map]->width, 2u);
  ASSERT_EQ(m->meshes[0].uvs.size(), 3u);
  EXPECT_EQ(m->meshes[0].uvs[0][1], (TexCoord{1, 1}));  // vt 1 0: v flipped
  EXPECT_EQ(m->meshes[0].uvs[1][2], (TexCoord{0, 0}));  // vt 0 1
  EXPECT_TRUE(std::isnan(m->meshes[0].uvs[2][2][0]));   // `4` has no vt
  auto side = ModelSideFiles(dir.path() + "/m.obj");
  ASSERT_TRUE(side.ok()) << side.status();
  EXPECT_EQ(*side, (std::vector<std::string>{"m.mtl", "tex/kd.png", "tex/ke.png"}));
  std::filesystem::remove(dir.path() + "/tex/ke.png");
  auto missing = Load(dir.path() + "/m.obj");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("material 'b': missing image file 'tex/ke.png'"),
            std::string::npos)
      << missing.status();
}

}  // namespace
}  // namespace treeray
