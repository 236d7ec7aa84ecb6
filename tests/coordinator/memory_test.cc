// Memory per element as a user measures it: the whole `treeray render`
// process's peak resident set (getrusage of the child), for a generated
// mesh against a one-sphere scene with the same settings. The bound has a
// margin over the measured figure (tests/bench/README.md, big scenes), so
// that a regression to per-element records (about 1 KB a triangle before)
// fails while allocator noise does not.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;
using ::treeray::testing::WriteGridPly;

std::string Scene(const std::string& object) {
  return absl::StrCat(R"({"image": {"width": 64, "height": 64},
    "camera": {"position": [0, 0, 2], "look_at": [0, 0, 0], "vfov_deg": 40},
    "lights": [{"type": "point", "position": [1, 1, 3], "color": [1, 1, 1]}],
    "objects": [)",
                      object, "]}");
}

// The peak resident set of `treeray render SCENE`, in bytes; -1 on failure.
int64_t PeakRss(const std::string& scene, const std::string& out) {
  const std::string bin = std::string(TREERAY_BIN_DIR) + "/treeray";
  const pid_t pid = fork();
  if (pid == 0) {
    execl(bin.c_str(), bin.c_str(), "render", scene.c_str(), "-o", out.c_str(), "--threads", "2",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  int status = 0;
  rusage ru{};
  if (pid < 0 || wait4(pid, &status, 0, &ru) != pid || !WIFEXITED(status) ||
      WEXITSTATUS(status) != 0)
    return -1;
  return static_cast<int64_t>(ru.ru_maxrss) * 1024;
}

TEST(Memory, AMeshTriangleCostsUnder300BytesAtItsPeak) {
  ScratchDir dir;
  const int n = 400;  // 320,000 triangles
  WriteGridPly(dir.path() + "/grid.ply", n);
  const std::string empty =
      dir.Write("empty.json", Scene(R"({"type": "sphere", "center": [0, 0, 0], "radius": 0.1})"));
  const std::string mesh = dir.Write("mesh.json", Scene(R"({"type": "mesh", "file": "grid.ply"})"));
  const int64_t base = PeakRss(empty, dir.path() + "/e.png");
  const int64_t peak = PeakRss(mesh, dir.path() + "/m.png");
  ASSERT_GT(base, 0);
  ASSERT_GT(peak, 0);
  const double per = static_cast<double>(peak - base) / (2.0 * n * n);
  std::printf("%.0f bytes per triangle over an empty render (peak %.0f MB)\n", per,
              peak / 1048576.0);
  EXPECT_LT(per, 300.0);
}

}  // namespace
}  // namespace treeray
