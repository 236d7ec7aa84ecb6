// Reads triangle meshes from PLY (binary bodies directly, ASCII via assimp) and Wavefront OBJ (via
// tinyobjloader) into triangles in the file's face order, faces with more
// than three vertices fanned from their first vertex.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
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
  size_t face_count = 0;  // faces in the file, before fanning
};

// Errors name the file and the face or vertex (counted from 1).
absl::StatusOr<MeshData> LoadMesh(const std::string& path);

// A PLY file through assimp, as LoadMesh reads ASCII bodies; binary ones
// LoadMesh reads itself. For tests that compare the two.
absl::StatusOr<MeshData> LoadPlyWithAssimp(const std::string& path);

}  // namespace treeray
