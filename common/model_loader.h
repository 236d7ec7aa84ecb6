// Reads a whole model made by another tool: glTF 2.0 (.gltf, .glb) or
// Wavefront OBJ with its MTL. What it gives the scene loader: each mesh's
// triangles as the file stores them, the instances that place them,
// materials mapped to the Whitted model (README, "Models"), and a glTF's
// first camera and punctual lights. Side files (a .gltf's buffers, an
// OBJ's .mtl) are read through a resolver, so that an upload's model reads
// only what the upload carried. Errors name the file and what in it is
// wrong, with its glTF path (`meshes[0].primitives[1].indices`).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry.h"
#include "common/mesh_loader.h"
#include "common/scene.h"
#include "glm/mat4x4.hpp"

namespace treeray {

// A triangle whose material the file does not give (an OBJ face with no
// `usemtl`): it takes the object's.
inline constexpr uint32_t kNoModelMaterial = 0xFFFFFFFFu;

// One mesh of the model in its own coordinates: a glTF primitive, or an
// OBJ file's faces. Faces are triangles in the file's order (strips and
// fans unrolled, polygons fanned from their first vertex).
struct ModelMesh {
  MeshData data;
  std::vector<uint32_t> material;  // per triangle: Model::materials index, or kNoModelMaterial
  // Per triangle, its corners' texture coordinates ((0, 0) the image's
  // top-left; a NaN corner: none), read only where a material has a map,
  // else empty.
  std::vector<std::array<TexCoord, 3>> uvs;
};

// A mesh placed in the model: glTF instances a mesh by naming it from
// several nodes, and each placement becomes elements of its own.
struct ModelInstance {
  uint32_t mesh = 0;
  glm::dmat4 transform{1.0};  // mesh coordinates -> model coordinates
};

struct ModelCamera {
  CameraSpec spec;
  double aspect = 0;  // width / height as the file gives it; 0: it gives none
};

struct Model {
  std::vector<Material> materials;  // maps index `textures`
  TextureSet textures;              // the base-colour and emission maps the materials use
  std::vector<ModelMesh> meshes;
  std::vector<ModelInstance> instances;  // in element order
  std::optional<ModelCamera> camera;     // glTF: the first camera of the node graph
  std::vector<Light> lights;             // glTF KHR_lights_punctual, in model coordinates
  // What the file has that treeray leaves out (a spot light's cone, an
  // orthographic camera, points and lines): said in the load report.
  std::vector<std::string> dropped;
};

// True for the extensions LoadModel reads: .gltf, .glb and .obj (any case).
bool IsModelFile(const std::string& name);

// Reads the model at `path`; side files through `resolve`, by the names
// the model gives them (a "mesh" object's OBJ is read without its MTL, by
// common/mesh_loader.h).
// `maps` false: the materials' maps are not read (no image decoded, no
// texture coordinate), for a caller that needs only the model's shape,
// camera and lights (cli/model_scene.h frames a model so).
struct ModelReadOptions {
  bool maps = true;
};
absl::StatusOr<Model> LoadModel(const std::string& path, const SideFileResolver& resolve,
                                const ModelReadOptions& options = {});

// The side files a model names (a .gltf's buffers that are not data URIs
// and the image files of the maps its materials use, an OBJ's `mtllib`
// files), as it names them, decoded from URI form: what an upload must
// carry beside the model, and no more.
absl::StatusOr<std::vector<std::string>> ModelSideFiles(const std::string& path);

// The README's table, as functions: what the scene loader gives each
// element of a model.
Material MaterialFromMtl(const MtlMaterial& m);

// Where a side file named `uri` by the model at `model_name` (a scene's
// "file" string) is, as a name of the same kind: joined to the model's
// folder and made lexically normal. An absolute name or one that leaves
// the scene's folder is an error.
absl::StatusOr<std::string> SideFileName(const std::string& model_name, const std::string& uri);

}  // namespace treeray
