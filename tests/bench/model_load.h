// `treeray_bench model-load`: a model's load time and bytes per triangle,
// against the same triangles written as binary PLY and loaded as a mesh.
#pragma once

#include <string>

namespace treeray {

// Loads `model` (.gltf, .glb, .obj) as a scene object `repeat` times, writes
// its placed triangles to `ply` (binary, float) and loads that as a mesh
// object as often, alternating; appends a row to `csv` and prints it.
int ModelLoadBench(const std::string& model, const std::string& ply, const std::string& csv,
                   int repeat);

}  // namespace treeray
