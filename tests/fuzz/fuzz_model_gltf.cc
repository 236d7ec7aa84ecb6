// The glTF reader (our shape check, tinygltf, and our accessor, index and
// node-graph checks) on arbitrary bytes, as an upload may carry them: as
// .gltf, or as .glb when the input starts with glTF's binary magic. Side
// files are refused, as an upload's that were not sent; every triangle's
// indices must be in range.
#include <cmath>
#include <cstdint>
#include <cstring>

#include "common/model_loader.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool binary = size >= 4 && std::memcmp(data, "glTF", 4) == 0;
  const std::string path = treeray::fuzz::WriteInput(data, size, binary ? ".glb" : ".gltf");
  auto m = treeray::LoadModel(path, [](const std::string&) -> absl::StatusOr<std::string> {
    return absl::InvalidArgumentError("not sent");
  });
  if (m.ok())
    for (const treeray::ModelMesh& mesh : m->meshes) {
      treeray::fuzz::CheckIndexes(mesh.data.triangles, mesh.data.positions.size(),
                                  mesh.data.normals.size());
      if (mesh.material.size() != mesh.data.triangles.size()) __builtin_trap();
      for (uint32_t k : mesh.material)
        if (k != treeray::kNoModelMaterial && k >= m->materials.size()) __builtin_trap();
      if (!mesh.uvs.empty() && mesh.uvs.size() != mesh.data.triangles.size()) __builtin_trap();
    }
  if (m.ok()) {
    // Every map names a texture of the model, each of the size it says,
    // and moves its coordinates by finite numbers (the wire refuses others).
    for (const treeray::Material& mat : m->materials) {
      for (uint32_t t : {mat.base_map, mat.emission_map})
        if (t != treeray::kNoTexture && t >= m->textures.size()) __builtin_trap();
      for (const treeray::UvTransform* x : {&mat.base_uv, &mat.emission_uv})
        for (double v : x->m)
          if (!std::isfinite(v)) __builtin_trap();
    }
    for (const auto& t : m->textures)
      if (!t || !treeray::CheckTexture(*t, "fuzz").ok()) __builtin_trap();
  }
  return 0;
}
