// Reads triangle meshes from PLY (via assimp) and Wavefront OBJ (via
// tinyobjloader) into triangles in the file's face order, faces with more
// than three vertices fanned from their first vertex.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace treeray {

struct MeshTriangle {
  std::array<Vec3, 3> p;
  std::array<Vec3, 3> n;  // meaningful only when has_normals
  bool has_normals = false;
};

struct MeshData {
  std::vector<MeshTriangle> triangles;
  size_t vertex_count = 0;
  size_t face_count = 0;  // faces in the file, before fanning
};

// Errors name the file and the face or vertex (counted from 1).
absl::StatusOr<MeshData> LoadMesh(const std::string& path);

}  // namespace treeray
