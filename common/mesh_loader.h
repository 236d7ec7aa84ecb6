// Reads triangle meshes from PLY (binary bodies directly, ASCII via assimp) and Wavefront OBJ (via
// tinyobjloader) into triangles in the file's face order, faces with more
// than three vertices fanned from their first vertex.
#pragma once

#include <array>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/element.h"
#include "common/geometry.h"

namespace treeray {

// One triangle as indices into MeshData's arrays; normal indices are -1
// unless every corner has a vertex normal (then the face is smooth).
struct MeshTriangle {
  std::array<uint32_t, 3> v;
  std::array<int32_t, 3> n;
  bool has_normals() const { return n[0] >= 0; }
};

struct MeshData {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;
  std::vector<MeshTriangle> triangles;
};

// A streamed mesh's vertex positions and normals, which its triangles
// index: in float when the file stores them so (exactly its values, at
// half the bytes of double), else in double.
class MeshVertices {
 public:
  MeshVertices() = default;
  explicit MeshVertices(const MeshData& whole);  // a mesh read whole
  size_t positions() const { return single_ ? pf_.size() / 3 : pd_.size() / 3; }
  size_t normals() const { return single_ ? nf_.size() / 3 : nd_.size() / 3; }
  Vec3 position(size_t i) const { return single_ ? Get(pf_, i) : Get(pd_, i); }
  Vec3 normal(size_t i) const { return single_ ? Get(nf_, i) : Get(nd_, i); }

  // Building: `single` when every coordinate is a float's.
  void Reset(bool single, size_t positions, size_t normals);
  void AddPosition(const Vec3& p) { single_ ? Put(pf_, p) : Put(pd_, p); }
  void AddNormal(const Vec3& n) { single_ ? Put(nf_, n) : Put(nd_, n); }

 private:
  template <typename T>
  static Vec3 Get(const std::vector<T>& a, size_t i) {
    return Vec3(a[3 * i], a[3 * i + 1], a[3 * i + 2]);
  }
  template <typename T>
  static void Put(std::vector<T>& a, const Vec3& p) {
    for (int i = 0; i < 3; ++i) a.push_back(static_cast<T>(p[i]));
  }
  bool single_ = false;
  std::vector<float> pf_, nf_;
  std::vector<double> pd_, nd_;
};

// Receives a streamed mesh: its vertices (all read before the first
// face) and its next triangles in file order.
using MeshBlockFn =
    std::function<absl::Status(const MeshVertices&, absl::Span<const MeshTriangle>)>;

// Reads the mesh at `path` a block of triangles at a time (at least one
// block, perhaps empty), until every triangle is given or `block` fails. A binary PLY body is read
// in blocks and its faces are never held whole; other files are read whole and given as one block.
// Errors name the file and the face or vertex.
absl::Status ReadMesh(const std::string& path, const MeshBlockFn& block);

// Errors name the file and the face or vertex (counted from 1).
absl::StatusOr<MeshData> LoadMesh(const std::string& path);

// A material of an OBJ's MTL file as the file gives it; a field the file
// leaves out keeps tinyobjloader's default (black colours, Ns 1, Ni 1,
// d 1, illum 0). Models map it to the Whitted model (common/model_loader.h).
struct MtlMaterial {
  std::string name;
  Vec3 kd{0}, ks{0}, ke{0}, tf{0};
  double ns = 1, ni = 1, d = 1;
  int illum = 0;
  // map_Kd and map_Ke image files as named (backslashes made slashes); empty: none.
  std::string map_kd, map_ke;
};

// Where a model's side file (an OBJ's `mtllib`, a glTF's buffer), named as
// the model names it, is to be read from, or why it may not be.
using SideFileResolver = std::function<absl::StatusOr<std::string>(const std::string& name)>;

// An OBJ's materials and which of them each triangle has.
struct ObjMaterials {
  std::vector<MtlMaterial> materials;
  std::vector<int32_t> triangle_material;  // per triangle; -1: none (no usemtl, or an unknown name)
  // Per triangle, its corners' texture coordinates as glTF places them
  // ((0, 0) top-left: OBJ's v is flipped, 1 − v), when a material has a
  // map; a corner without `vt` is NaN. Empty when no material has one.
  std::vector<std::array<TexCoord, 3>> triangle_uv;
};

// An OBJ file whole, with the MTL files its `mtllib` statements name read
// through `resolve`; a missing one is an error naming it.
absl::StatusOr<MeshData> LoadObjWithMaterials(const std::string& path,
                                              const SideFileResolver& resolve, ObjMaterials& out);

// The names an OBJ's `mtllib` statements give, in order, without repeats.
absl::StatusOr<std::vector<std::string>> ObjMaterialFiles(const std::string& path);
// The image files an MTL file's `map_Kd` and `map_Ke` statements name (the
// maps treeray reads), as MtlMaterial names them, without repeats.
absl::StatusOr<std::vector<std::string>> MtlMapFiles(const std::string& path);

// A PLY file through assimp, as LoadMesh reads ASCII bodies; binary ones
// LoadMesh reads itself. For tests that compare the two.
absl::StatusOr<MeshData> LoadPlyWithAssimp(const std::string& path);

}  // namespace treeray
