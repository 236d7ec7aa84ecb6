// The treeray CLI as a user runs it: exit codes, the summary line, no
// output file on bad input, the stats file.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "common/image.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::ScratchDir;

TEST(Cli, RendersWithSummaryAndStats) {
  ScratchDir dir;
  const std::string out = dir.path() + "/c.png", stats = dir.path() + "/s.json";
  RunResult r =
      RunCli(absl::StrCat("render ", ::treeray::testing::ScenePath("cornell.json"), " -o ", out,
                          " --width 40 --height 30 --spp 2 --threads 2 --stats ", stats));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("Mrays/s"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("shadow"), std::string::npos) << r.output;
  EXPECT_TRUE(std::filesystem::exists(out));
  std::ifstream f(stats);
  nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["image"]["width"], 40);
  EXPECT_EQ(j["image"]["spp"], 2);
  EXPECT_EQ(j["rays"]["primary"], 40 * 30 * 2);
  EXPECT_GT(j["rays"]["shadow"].get<int>(), 0);
}

// OpenImageIO is not linked into the CLI (its libraries took most of a
// second to bind at every start); the image-file module is loaded when an
// image is written, and a missing module is an error naming it.
TEST(Cli, ImageLibrariesAreLoadedOnlyToWriteImages) {
  const RunResult deps =
      ::treeray::testing::RunShell(absl::StrCat("readelf -d ", TREERAY_BIN_DIR, "/treeray"));
  ASSERT_EQ(deps.exit_code, 0) << deps.output;
  EXPECT_NE(deps.output.find("NEEDED"), std::string::npos) << deps.output;
  EXPECT_EQ(deps.output.find("OpenImageIO"), std::string::npos) << deps.output;
  ScratchDir dir;
  const std::string scene = ::treeray::testing::ScenePath("cornell.json");
  RunResult r =
      RunCli(absl::StrCat("render ", scene, " -o ", dir.path(), "/a.pfm --width 8 --height 6"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = ::treeray::testing::RunShell(absl::StrCat("TREERAY_IMAGE_IO=", dir.path(), "/none.so ",
                                                TREERAY_BIN_DIR, "/treeray render ", scene, " -o ",
                                                dir.path(), "/b.exr --width 8 --height 6"));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("image files: cannot load " + dir.path() + "/none.so"), std::string::npos)
      << r.output;
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/b.exr"));
  // PFM and PNG are written without the module; the PNG reads back (through it) as the PFM, to 8
  // bits.
  r = ::treeray::testing::RunShell(absl::StrCat("TREERAY_IMAGE_IO=", dir.path(), "/none.so ",
                                                TREERAY_BIN_DIR, "/treeray render ", scene, " -o ",
                                                dir.path(), "/d.png --width 8 --height 6"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  auto png = ReadImage(dir.path() + "/d.png");
  auto pfm = ReadImage(dir.path() + "/a.pfm");
  ASSERT_TRUE(png.ok() && pfm.ok());
  auto diff = CompareImagesClamped(*png, *pfm);
  ASSERT_TRUE(diff.ok());
  EXPECT_LT(diff->max_abs, 0.01);
  r = ::treeray::testing::RunShell(absl::StrCat("TREERAY_IMAGE_IO=", dir.path(), "/none.so ",
                                                TREERAY_BIN_DIR, "/treeray render ", scene, " -o ",
                                                dir.path(), "/c.pfm --width 8 --height 6"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
}

TEST(Cli, BadSceneExitsTwoAndWritesNothing) {
  ScratchDir dir;
  const std::string scene = dir.Write("bad.json", R"({"image": {"width": 4, "height": 4},
    "camera": {"position": [0,0,0], "look_at": [0,0,-1], "vfov_deg": 40},
    "objects": [{"type": "sphere", "center": [0,0,-3], "radus": 1}]})");
  const std::string out = dir.path() + "/never.png";
  RunResult r = RunCli(absl::StrCat("render ", scene, " -o ", out));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("objects[0].radus: unknown field"), std::string::npos) << r.output;
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(Cli, MissingMeshExitsTwo) {
  ScratchDir dir;
  const std::string scene = dir.Write("m.json", R"({"image": {"width": 4, "height": 4},
    "camera": {"position": [0,0,0], "look_at": [0,0,-1], "vfov_deg": 40},
    "objects": [{"type": "mesh", "file": "gone.ply"}]})");
  RunResult r = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(), "/x.png"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("objects[0].file"), std::string::npos) << r.output;
}

TEST(Cli, FloatOutputsKeepLinearValues) {
  ScratchDir dir;
  for (const char* ext : {"exr", "pfm"}) {
    const std::string out = absl::StrCat(dir.path(), "/c.", ext);
    RunResult r = RunCli(absl::StrCat("render ", ::treeray::testing::ScenePath("cornell.json"),
                                      " -o ", out, " --width 20 --height 20"));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    auto img = ReadImage(out);
    ASSERT_TRUE(img.ok()) << img.status();
    double peak = 0;
    for (const Vec3& p : img->pixels) peak = std::max(peak, p.x);
    EXPECT_GT(peak, 1.0) << ext << ": float output must keep values above 1 (the lamp's hot spot)";
  }
}

TEST(Cli, UnsupportedOutputExtensionExitsTwo) {
  RunResult r = RunCli(
      absl::StrCat("render ", ::treeray::testing::ScenePath("cornell.json"), " -o /tmp/x.bmpx"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

TEST(Cli, TreeJsonReportsEveryShareScene) {
  for (const char* scene :
       {"cornell.json", "bunny.json", "spheres.json", "stiff-samebox.json", "stiff-far.json"}) {
    RunResult r = RunCli(absl::StrCat("tree ", ::treeray::testing::ScenePath(scene),
                                      " --nodes 15 --edits 300 --seed 4 --json"));
    ASSERT_EQ(r.exit_code, 0) << scene << ": " << r.output;
    nlohmann::json j = nlohmann::json::parse(r.output);
    EXPECT_TRUE(j["invariants_ok"].get<bool>()) << scene;
    ASSERT_EQ(j["slots"].size(), 15u);
    uint64_t sum = 0;
    for (const auto& s : j["slots"]) sum += s["elements"].get<uint64_t>();
    EXPECT_EQ(sum, j["elements"].get<uint64_t>());
    EXPECT_EQ(j["slots"][4]["code"], "LRC");
    for (const char* key : {"max_over_mean", "empty_slots", "over_capacity"})
      EXPECT_TRUE(j.contains(key)) << key;
  }
}

TEST(Cli, TreeTextShowsSlotsAndBalance) {
  RunResult r = RunCli(absl::StrCat("tree ", ::treeray::testing::ScenePath("suzanne.json"),
                                    " --nodes 7 --capacity 300"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("LLC"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("invariants: ok"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("max/mean"), std::string::npos) << r.output;
  EXPECT_EQ(RunCli("tree /nonexistent.json --nodes 3").exit_code, 2);
  // Capacity in bytes: 64 KiB of element records per node.
  RunResult bytes = RunCli(absl::StrCat("tree ", ::treeray::testing::ScenePath("suzanne.json"),
                                        " --nodes 7 --capacity 64KiB --json"));
  ASSERT_EQ(bytes.exit_code, 0) << bytes.output;
  EXPECT_EQ(nlohmann::json::parse(bytes.output)["capacity"].get<uint64_t>(),
            65536 / sizeof(Element));
  EXPECT_EQ(RunCli(absl::StrCat("tree ", ::treeray::testing::ScenePath("suzanne.json"),
                                " --capacity 12XB"))
                .exit_code,
            2);
  EXPECT_EQ(
      RunCli(absl::StrCat("tree ", ::treeray::testing::ScenePath("suzanne.json"), " --nodes -1"))
          .exit_code,
      2);
}

}  // namespace
}  // namespace treeray
