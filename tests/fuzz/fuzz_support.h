// What the fuzz targets share: the bytes of one input as a file (the mesh
// loaders read paths), named per process so parallel jobs do not collide.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <string>

namespace treeray::fuzz {

inline std::string WriteInput(const uint8_t* data, size_t size, const char* extension) {
  const std::string path = "/tmp/treeray_fuzz_" + std::to_string(getpid()) + extension;
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

// The mesh loaders' contract: a triangle's corners index the vertices
// (and normals, when it has them) that came with it. A break is a crash,
// which libFuzzer keeps.
template <typename Triangles>
void CheckIndexes(const Triangles& tris, size_t positions, size_t normals) {
  for (const auto& t : tris)
    for (int k = 0; k < 3; ++k)
      if (t.v[k] >= positions || (t.has_normals() && (t.n[k] < 0 || static_cast<size_t>(t.n[k]) >= normals)))
        __builtin_trap();
}

}  // namespace treeray::fuzz
