#include "tests/testing/test_support.h"

#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "common/scene_loader.h"

namespace treeray::testing {

std::string SceneDir() { return std::string(TREERAY_SOURCE_DIR) + "/scenes"; }
std::string ScenePath(const std::string& name) { return SceneDir() + "/" + name; }

ScratchDir::ScratchDir() {
  static std::atomic<int> counter{0};
  const char* tmp = std::getenv("TEST_TMPDIR");
  std::filesystem::path base = tmp ? tmp : std::filesystem::temp_directory_path();
  path_ = (base / absl::StrCat("treeray-test-", getpid(), "-", counter++)).string();
  std::filesystem::create_directories(path_);
}

ScratchDir::~ScratchDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::string ScratchDir::Write(const std::string& name, const std::string& content) const {
  const std::string p = path_ + "/" + name;
  std::ofstream(p, std::ios::binary) << content;
  return p;
}

absl::StatusOr<Scene> SceneFromJson(const std::string& json, const std::string& base_dir) {
  return ParseScene(json, base_dir);
}

absl::StatusOr<FrameResult> RenderProjectScene(const std::string& name, int width, int height,
                                               RecursionMode mode, int threads, int nodes,
                                               bool whole_copies) {
  auto scene = LoadSceneFile(ScenePath(name));
  if (!scene.ok()) return scene.status();
  if (width > 0) scene->image.width = width;
  if (height > 0) scene->image.height = height;
  RenderOptions options;
  options.mode = mode;
  options.threads = threads;
  options.nodes = nodes;
  if (!whole_copies) options.whole_copy_bytes = 0;
  return RenderFrame(*std::move(scene), options);
}

RunResult RunCli(const std::string& args) {
  return RunShell(absl::StrCat(TREERAY_BIN_DIR, "/treeray ", args));
}

RunResult RunShell(const std::string& command) {
  const std::string cmd = command + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int status = pclose(p);
  return {WEXITSTATUS(status), out};
}

void WriteGridPly(const std::string& path, int n) {
  std::ofstream out(path, std::ios::binary);
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << (n + 1) * (n + 1)
      << "\nproperty float x\nproperty float y\nproperty float z\nelement face " << 2 * n * n
      << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (int y = 0; y <= n; ++y)
    for (int x = 0; x <= n; ++x) {
      const float p[3] = {static_cast<float>(x) / n - 0.5f, static_cast<float>(y) / n - 0.5f,
                          0.02f * std::sin(0.37f * x) * std::cos(0.23f * y)};
      out.write(reinterpret_cast<const char*>(p), sizeof p);
    }
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      const int32_t a = y * (n + 1) + x, b = a + 1, c = a + n + 1, d = c + 1;
      const int32_t t[2][3] = {{a, b, d}, {a, d, c}};
      for (const auto& tri : t) {
        const uint8_t three = 3;
        out.write(reinterpret_cast<const char*>(&three), 1);
        out.write(reinterpret_cast<const char*>(tri), sizeof tri);
      }
    }
}

}  // namespace treeray::testing
