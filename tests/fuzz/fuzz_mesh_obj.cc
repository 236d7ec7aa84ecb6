// The OBJ loader (tinyobjloader, and our checks on what it gives) on
// arbitrary bytes; every index it gives must be in range.
#include <cstdint>

#include "common/mesh_loader.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = treeray::fuzz::WriteInput(data, size, ".obj");
  if (auto m = treeray::LoadMesh(path); m.ok())
    treeray::fuzz::CheckIndexes(m->triangles, m->positions.size(), m->normals.size());
  return 0;
}
