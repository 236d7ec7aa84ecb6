// What the fuzz targets share: the bytes of one input as a file (the mesh
// loaders read paths), named per process so parallel jobs do not collide.
#pragma once

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace treeray::fuzz {

inline void WriteFile(const std::string& path, const void* data, size_t size) {
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
}

inline std::string WriteInput(const uint8_t* data, size_t size, const char* extension) {
  const std::string path = "/tmp/treeray_fuzz_" + std::to_string(getpid()) + extension;
  WriteFile(path, data, size);
  return path;
}

// Seed n of a target whose inputs are one byte (`kind`) then a protobuf.
inline void WriteSeed(const char* dir, int n, char kind, const std::string& message) {
  const std::string bytes = std::string(1, kind) + message;
  WriteFile(std::string(dir) + "/seed" + std::to_string(n), bytes.data(), bytes.size());
}

// TREERAY_FUZZ_SEEDS=DIR: `write(DIR)` makes the seed corpus and the
// process exits; for LLVMFuzzerInitialize.
template <typename Write>
int SeedsOnRequest(Write write) {
  if (const char* dir = std::getenv("TREERAY_FUZZ_SEEDS")) {
    write(dir);
    std::exit(0);
  }
  return 0;
}

// The mesh loaders' contract: a triangle's corners index the vertices
// (and normals, when it has them) that came with it. A break is a crash,
// which libFuzzer keeps.
template <typename Triangles>
void CheckIndexes(const Triangles& tris, size_t positions, size_t normals) {
  for (const auto& t : tris)
    for (int k = 0; k < 3; ++k)
      if (t.v[k] >= positions ||
          (t.has_normals() && (t.n[k] < 0 || static_cast<size_t>(t.n[k]) >= normals)))
        __builtin_trap();
}

}  // namespace treeray::fuzz
