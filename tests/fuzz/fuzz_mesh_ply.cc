// The PLY loader on arbitrary bytes: whole (LoadMesh) and streamed in
// blocks (ReadMesh), ASCII and binary bodies, both byte orders. What the
// loader gives must keep its contract: every index in range.
#include <cstdint>

#include "common/mesh_loader.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = treeray::fuzz::WriteInput(data, size, ".ply");
  if (auto m = treeray::LoadMesh(path); m.ok())
    treeray::fuzz::CheckIndexes(m->triangles, m->positions.size(), m->normals.size());
  (void)treeray::ReadMesh(
      path, [](const treeray::MeshVertices& v, absl::Span<const treeray::MeshTriangle> tris) {
        treeray::fuzz::CheckIndexes(tris, v.positions(), v.normals());
        return absl::OkStatus();
      });
  return 0;
}
