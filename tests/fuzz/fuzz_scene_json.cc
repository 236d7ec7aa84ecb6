// The scene file's JSON loader on arbitrary bytes: whole (ParseScene), as
// a stream (StreamScene, what the coordinator validates uploads with) and
// the mesh-file listing (SceneMeshFiles). Mesh files resolve to a path
// that does not exist, so their errors are exercised, not the disk.
#include <cstdint>
#include <sstream>
#include <string>

#include "common/scene_loader.h"

namespace {

class DiscardingSink : public treeray::ElementSink {
 public:
  absl::Status Add(const treeray::Element&) override { return absl::OkStatus(); }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const treeray::MeshResolver nowhere = [](const std::string& file) {
    return "/nonexistent/treeray/" + file;
  };
  (void)treeray::ParseScene(text, nowhere);
  (void)treeray::SceneMeshFiles(text);
  std::istringstream in(text);
  DiscardingSink sink;
  (void)treeray::StreamScene(in, nowhere, sink);
  return 0;
}
