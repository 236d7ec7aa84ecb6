// Frames far larger than any film the processes may hold, over real
// daemons: the coordinator passes the strips on, each node keeps sums
// only for the strip in flight and the CLI writes rows as they come; a
// progressive, tiled frame's sums wait between passes in the coordinator's
// temporary file. The peaks come from /proc (and the CLI's own, from its
// --stats); no timing.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/image.h"
#include "tests/testing/local_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::LocalCluster;
using ::treeray::testing::PeakResidentBytes;
using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::ScratchDir;

// The ball scene at `width` x `height` and `spp`: mostly background (each
// pixel still goes through every stage), with a lit sphere in the middle.
std::string WriteBallScene(ScratchDir& dir, int width, int height, int spp) {
  return dir.Write("ball.json",
                   absl::StrCat(R"({"image": {"width": )", width, R"(, "height": )", height, R"(},
    "camera": {"position": [0, 0, 6], "look_at": [0, 0, 0], "vfov_deg": 40},
    "render": {"spp": )",
                                spp, R"(},
    "lights": [{"type": "point", "position": [2, 3, 4], "color": [1, 1, 1]}],
    "materials": {"red": {"diffuse": [0.8, 0.2, 0.2]}},
    "objects": [{"type": "sphere", "center": [0, 0, 0], "radius": 0.4, "material": "red"}]})"));
}

// Three daemons and a coordinator, with their idle peaks.
struct ThreeDaemons {
  LocalCluster cluster;
  std::vector<uint64_t> idle;  // per slot
  uint64_t coordinator_idle = 0;
  bool Start() {
    if (!cluster.Start(3, 1).ok()) return false;
    for (int k = 1; k <= 3; ++k) idle.push_back(PeakResidentBytes(cluster.Pid(k)));
    coordinator_idle = PeakResidentBytes(cluster.CoordinatorPid());
    return true;
  }
};

TEST(FilmBounds, A4096SquareFrameOverDaemonsStaysWithinTheFilmBounds) {
  // Shadow memory and redzones are not the processes' own.
  if (::treeray::testing::kSanitized) GTEST_SKIP() << "peaks are not the processes' own here";
  ScratchDir dir;
  const std::string scene = WriteBallScene(dir, 4096, 4096, 1);
  ThreeDaemons d;
  ASSERT_TRUE(d.Start());
  LocalCluster& cluster = d.cluster;
  const std::vector<uint64_t>& idle = d.idle;
  const uint64_t coordinator_idle = d.coordinator_idle;
  const RunResult r =
      RunCli(absl::StrCat("render ", scene, " -o ", dir.path(), "/ball.png --stats ", dir.path(),
                          "/stats.json --coordinator ", cluster.coordinator()));
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  constexpr uint64_t kMiB = uint64_t{1} << 20, kPixels = uint64_t{4096} * 4096;
  const uint64_t coordinator = PeakResidentBytes(cluster.CoordinatorPid());
  std::printf("coordinator: peak %.1f MB (idle %.1f MB)\n", coordinator / 1048576.0,
              coordinator_idle / 1048576.0);
  EXPECT_LE(coordinator, 200 * kMiB) << "the coordinator held more than strips";
  for (int k = 1; k <= 3; ++k) {
    const uint64_t peak = PeakResidentBytes(cluster.Pid(k));
    std::printf("slot %d: peak %.1f MB, %.1f MB over its idle\n", k, peak / 1048576.0,
                (peak - idle[k - 1]) / 1048576.0);
    EXPECT_LE(peak - idle[k - 1], 64 * kMiB) << "slot " << k << " held more than a strip's film";
  }
  std::ifstream stats(dir.path() + "/stats.json");
  const nlohmann::json j = nlohmann::json::parse(stats, nullptr, /*allow_exceptions=*/false);
  ASSERT_TRUE(j.is_object() && j.contains("peak_resident_bytes"));
  const uint64_t cli = j["peak_resident_bytes"].get<uint64_t>();
  std::printf("CLI: peak %.1f MB, %.2f B/pixel\n", cli / 1048576.0,
              static_cast<double>(cli) / kPixels);
  EXPECT_GT(cli, 0u);
  EXPECT_LE(cli, 16 * kPixels + 100 * kMiB) << "the CLI held more than rows";
  EXPECT_TRUE(cluster.Stop());
}

TEST(FilmBounds, AProgressiveTiledFrameOverDaemonsKeepsNoWholeFrameAtTheCoordinator) {
  if (::treeray::testing::kSanitized) GTEST_SKIP() << "peaks are not the processes' own here";
  ScratchDir dir;
  // 2048 x 1536 in two passes of two tiles: the passes' sums for the whole
  // frame would take 192 MB and its image 72 MB.
  const std::string scene = WriteBallScene(dir, 2048, 1536, 2);
  ThreeDaemons d;
  ASSERT_TRUE(d.Start());
  LocalCluster& cluster = d.cluster;
  const std::vector<uint64_t>& idle = d.idle;
  const uint64_t coordinator_idle = d.coordinator_idle;
  const RunResult r = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(),
                                          "/passes.f64 --passes 2 --tiles 2 --coordinator ",
                                          cluster.coordinator()));
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  constexpr uint64_t kMiB = uint64_t{1} << 20;
  const uint64_t coordinator = PeakResidentBytes(cluster.CoordinatorPid());
  std::printf("coordinator: peak %.1f MB, %.1f MB over its idle\n", coordinator / 1048576.0,
              (coordinator - coordinator_idle) / 1048576.0);
  EXPECT_LE(coordinator - coordinator_idle, 64 * kMiB) << "the coordinator held more than strips";
  for (int k = 1; k <= 3; ++k) {
    const uint64_t peak = PeakResidentBytes(cluster.Pid(k));
    std::printf("slot %d: peak %.1f MB, %.1f MB over its idle\n", k, peak / 1048576.0,
                (peak - idle[k - 1]) / 1048576.0);
    EXPECT_LE(peak - idle[k - 1], 64 * kMiB) << "slot " << k << " held more than a strip's film";
  }
  // And the last pass is the one-pass frame, bit for bit.
  const RunResult one = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(),
                                            "/one.f64 --coordinator ", cluster.coordinator()));
  ASSERT_EQ(one.exit_code, 0) << one.output;
  auto a = ReadImage(dir.path() + "/passes.f64");
  auto b = ReadImage(dir.path() + "/one.f64");
  ASSERT_TRUE(a.ok() && b.ok());
  auto diff = CompareImages(*a, *b, 0);
  ASSERT_TRUE(diff.ok()) << diff.status();
  EXPECT_EQ(diff->max_abs, 0);
  EXPECT_TRUE(cluster.Stop());
}

}  // namespace
}  // namespace treeray
