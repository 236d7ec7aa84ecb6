// Test fixtures shared by every test binary: where the project's scenes
// are, scratch files that clean up after themselves, and small renders.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "common/image.h"
#include "common/scene.h"
#include "coordinator/embedded_cluster.h"

namespace treeray::testing {

// The project's own copy of the scenes (tests never read ../shared).
std::string SceneDir();
std::string ScenePath(const std::string& name);

// A fresh directory under the test temp dir, removed on destruction.
class ScratchDir {
 public:
  ScratchDir();
  ~ScratchDir();
  const std::string& path() const { return path_; }
  // Writes `content` to `name` inside the directory; returns its path.
  std::string Write(const std::string& name, const std::string& content) const;

 private:
  std::string path_;
};

// Parses a scene given as JSON text, meshes relative to `base_dir`.
absl::StatusOr<Scene> SceneFromJson(const std::string& json, const std::string& base_dir = ".");

// Loads a project scene and renders it at the given size (0 = file's).
// `whole_copies` false: a small scene's copies are of ancestors' sets only,
// so that rays travel between slots as a large scene's do.
absl::StatusOr<FrameResult> RenderProjectScene(const std::string& name, int width, int height,
                                               RecursionMode mode = RecursionMode::kAccumulate,
                                               int threads = 0, int nodes = 1,
                                               bool whole_copies = true);

struct RunResult {
  int exit_code;
  std::string output;  // stdout and stderr
};
// Runs build/bin/treeray with `args` (a shell word list).
RunResult RunCli(const std::string& args);
// Runs `command` through the shell, stdout and stderr together.
RunResult RunShell(const std::string& command);

// How many times slower this build runs than a plain one, for the waits
// and workloads of the multi-process tests: ThreadSanitizer's daemons
// trace about 10x slower (and uninstrumented Embree still runs at speed).
#if defined(__SANITIZE_THREAD__)
inline constexpr int kSlowdown = 10;
#else
inline constexpr int kSlowdown = 1;
#endif
// Built with AddressSanitizer or ThreadSanitizer: a pace that need not
// fill a cluster's queues (a lower bound on load does not hold).
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif

// A bumpy n x n grid as binary PLY at `path`: 2 n^2 triangles sharing
// (n+1)^2 vertices, in the unit square about the origin (z within 0.02).
void WriteGridPly(const std::string& path, int n);

}  // namespace treeray::testing
