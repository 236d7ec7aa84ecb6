// The cluster as separate processes: a treeray-coordinator and node
// daemons on 127.0.0.1 ephemeral ports, driven by `treeray render
// --coordinator` and `treeray status`, compared with the embedded render;
// and what happens when a node dies mid-render.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <nlohmann/json.hpp>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "common/image.h"
#include "tests/testing/local_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::kSlowdown;
using ::treeray::testing::LocalCluster;
using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::ScenePath;
using ::treeray::testing::ScratchDir;

class SevenNodeCluster : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cluster_ = new LocalCluster();
    const absl::Status st = cluster_->Start(7, 1);
    ASSERT_TRUE(st.ok()) << st;
  }
  static void TearDownTestSuite() {
    EXPECT_TRUE(cluster_->Stop()) << "a daemon did not stop cleanly on SIGTERM\n"
                                  << cluster_->Log(0);
    delete cluster_;
  }
  static LocalCluster* cluster_;
};
LocalCluster* SevenNodeCluster::cluster_ = nullptr;

struct Case {
  const char* scene;
  RecursionMode mode;
};

TEST_F(SevenNodeCluster, RemoteRenderIsBitIdenticalToEmbeddedOneSlot) {
  ScratchDir dir;
  for (const Case& c : {Case{"cornell-obj.json", RecursionMode::kAccumulate},
                        Case{"bunny.json", RecursionMode::kReturn},
                        Case{"spheres.json", RecursionMode::kAccumulate},
                        Case{"cornell.json", RecursionMode::kReturn},
                        Case{"stiff-glass.json", RecursionMode::kReturn},
                        Case{"stiff-far.json", RecursionMode::kAccumulate},
                        Case{"stiff-grazing.json", RecursionMode::kReturn},
                        // Models: a glTF with its buffer beside it, an OBJ with its MTL.
                        Case{"gltf-shelf.json", RecursionMode::kAccumulate},
                        Case{"gltf-textured.json", RecursionMode::kReturn},
                        Case{"cornell-mtl.json", RecursionMode::kReturn}}) {
    SCOPED_TRACE(c.scene);
    const std::string out = dir.path() + "/remote.f64", stats = dir.path() + "/stats.json";
    const RunResult r = RunCli(absl::StrCat(
        "render ", ScenePath(c.scene), " -o ", out, " --width 96 --height 72", " --mode ",
        RecursionModeName(c.mode), " --coordinator ", cluster_->coordinator(), " --stats ", stats));
    ASSERT_EQ(r.exit_code, 0) << r.output;
    auto remote = ReadImage(out);
    ASSERT_TRUE(remote.ok()) << remote.status();
    auto local = ::treeray::testing::RenderProjectScene(c.scene, 96, 72, c.mode, 0, 1);
    ASSERT_TRUE(local.ok()) << local.status();
    // Bit for bit: the remote image went through a float PFM, so the
    // embedded one goes through one too.
    ASSERT_TRUE(WriteImage(local->image, dir.path() + "/local.f64").ok());
    auto embedded = ReadImage(dir.path() + "/local.f64");
    ASSERT_TRUE(embedded.ok()) << embedded.status();
    auto diff = CompareImages(*remote, *embedded, 0);
    ASSERT_TRUE(diff.ok()) << diff.status();
    EXPECT_EQ(diff->max_abs, 0);
    std::ifstream sf(stats);
    const nlohmann::json j = nlohmann::json::parse(sf);
    EXPECT_EQ(j["nodes"], 7);
    EXPECT_EQ(j["rays"]["primary"], 96 * 72);
  }
}

// A model file given to `render` directly: the CLI makes its scene, the
// upload carries the model and its buffer, and the image equals the
// embedded render's bit for bit, in both modes.
TEST_F(SevenNodeCluster, AModelRenderedDirectlyIsBitIdenticalToEmbedded) {
  ScratchDir dir;
  // The second is textured: its image file goes with the upload.
  for (const char* model : {"meshes/shelf.gltf", "meshes/tiles.gltf"})
    for (RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn}) {
      SCOPED_TRACE(absl::StrCat(model, " ", RecursionModeName(mode)));
      const std::string remote = dir.path() + "/remote.f64", local = dir.path() + "/local.f64";
      const std::string common =
          absl::StrCat(" --width 64 --height 48 --mode ", RecursionModeName(mode));
      RunResult r = RunCli(absl::StrCat("render ", ScenePath(model), " -o ", remote, common,
                                        " --coordinator ", cluster_->coordinator()));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      r = RunCli(absl::StrCat("render ", ScenePath(model), " -o ", local, common));
      ASSERT_EQ(r.exit_code, 0) << r.output;
      auto a = ReadImage(remote), b = ReadImage(local);
      ASSERT_TRUE(a.ok() && b.ok());
      auto diff = CompareImages(*a, *b, 0);
      ASSERT_TRUE(diff.ok()) << diff.status();
      EXPECT_EQ(diff->max_abs, 0);
    }
}

// What a scene file's models leave out is said for a remote render as
// for an embedded one: the coordinator reads the models and says it.
TEST_F(SevenNodeCluster, ARemoteRenderSaysWhatItsModelsLeaveOut) {
  const std::string box =
      "/usr/share/assimp/models/glTF2/BoxTextured-glTF-pbrSpecularGlossiness/BoxTextured.gltf";
  if (!std::filesystem::exists(box)) GTEST_SKIP() << "assimp-testmodels not installed";
  ScratchDir dir;
  const std::string scene = dir.path() + "/s.json";
  std::filesystem::copy_file(box, dir.path() + "/box.gltf");
  for (const char* side : {"BoxTextured0.bin", "CesiumLogoFlat.png"})
    std::filesystem::copy_file(std::filesystem::path(box).parent_path() / side,
                               std::filesystem::path(dir.path()) / side);
  dir.Write("s.json", R"({"image": {"width": 16, "height": 16},
      "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
      "objects": [{"type": "gltf", "file": "box.gltf"}]})");
  const RunResult r = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(), "/s.png",
                                          " --coordinator ", cluster_->coordinator()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("s.json: left out: objects[0].file (box.gltf): materials[0]: "
                          "KHR_materials_pbrSpecularGlossiness"),
            std::string::npos)
      << r.output;
}

// `--passes` and `--tiles` against daemons: the image after each tile and
// pass reaches the CLI (written to -o, with the previous pass's estimated
// error), and the last equals a one-pass render's bit for bit.
TEST_F(SevenNodeCluster, ProgressivePassesEndInTheOnePassImage) {
  ScratchDir dir;
  const std::string one = dir.path() + "/one.f64", three = dir.path() + "/three.f64";
  const std::string args =
      absl::StrCat(" --width 64 --height 48 --spp 4 --coordinator ", cluster_->coordinator());
  RunResult r = RunCli(absl::StrCat("render ", ScenePath("cornell.json"), " -o ", one, args));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RunCli(absl::StrCat("render ", ScenePath("cornell.json"), " -o ", three, args,
                          " --passes 3 --tiles 2"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("tile 1/2 of pass 1/3: pixels 0..1535"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("tile 2/2 of pass 3/3: pixels 1536..3071"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("pass 1/3: 1 of 4 spp"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pass 2/3: 2 of 4 spp"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pass 3/3: 4 of 4 spp"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("pass 2's estimated error: RMSE"), std::string::npos) << r.output;
  auto a = ReadImage(one), b = ReadImage(three);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->pixels, b->pixels);
  // More passes than samples: bad input, exit 2.
  r = RunCli(
      absl::StrCat("render ", ScenePath("cornell.json"), " -o ", three, args, " --passes 5"));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("passes: 5 is not between 1 and the frame's 4 samples per pixel"),
            std::string::npos)
      << r.output;
}

TEST_F(SevenNodeCluster, StatusListsEverySlotHealthy) {
  const RunResult r = RunCli(absl::StrCat("status --coordinator ", cluster_->coordinator()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("7 of 7 slots registered"), std::string::npos) << r.output;
  for (int k = 1; k <= 7; ++k) {
    const std::string& addr = cluster_->node_address(k);
    const size_t at = r.output.find(addr);
    ASSERT_NE(at, std::string::npos) << addr << "\n" << r.output;
    const std::string line = r.output.substr(
        r.output.rfind('\n', at) + 1, r.output.find('\n', at) - r.output.rfind('\n', at) - 1);
    EXPECT_EQ(line.substr(0, line.find(' ')), std::to_string(k)) << line;
    EXPECT_NE(line.find(" ok"), std::string::npos) << line;
  }
}

TEST_F(SevenNodeCluster, BadInputIsReportedAsBadInput) {
  ScratchDir dir;
  const std::string scene = dir.Write("bad.json", R"({"image": {"width": 8, "height": 8},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "vfov_deg": 40},
    "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": -1}]})");
  const RunResult r = RunCli(absl::StrCat("render ", scene, " -o ", dir.path(),
                                          "/x.png --coordinator ", cluster_->coordinator()));
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("objects[0].radius"), std::string::npos) << r.output;
}

// The coordinator validates an upload as a stream and keeps none of it:
// a bad element deep in a big file (JSON, or a binary mesh's face) still
// fails naming it, and nothing of it is placed; the scene held before
// stays.
TEST_F(SevenNodeCluster, BadElementDeepInABigUploadFailsNamingItAndPlacesNothing) {
  ScratchDir dir;
  const std::string head = R"({"image": {"width": 16, "height": 12},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "vfov_deg": 40},
    "lights": [{"type": "point", "position": [0, 4, 0]}], "objects": [)";
  std::string good = head, bad = head;
  for (int i = 0; i < 100000; ++i) {
    const std::string sphere =
        absl::StrCat(i ? "," : "", R"({"type": "sphere", "center": [)", i % 100 - 50, ", ",
                     (i / 100) % 100 - 50, ", ", -100 - i / 10000, R"(], "radius": )");
    good += sphere + "0.4}";
    bad += sphere + (i == 87654 ? "0}" : "0.4}");
  }
  good += "]}";
  bad += "]}";
  const std::string cli =
      absl::StrCat(" -o ", dir.path(), "/x.f64 --coordinator ", cluster_->coordinator());
  RunResult r = RunCli("render " + dir.Write("good.json", good) + cli);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto placed_lines = [&] {
    size_t n = 0;
    for (int k = 1; k <= 7; ++k)
      for (size_t at = 0; (at = cluster_->Log(k).find("placed:", at)) != std::string::npos; ++at)
        ++n;
    return n;
  };
  const size_t placed_before = placed_lines();

  r = RunCli("render " + dir.Write("bad.json", bad) + cli);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("objects[87654].radius"), std::string::npos) << r.output;

  // A binary PLY of 60000 faces whose face 50000 names a vertex it lacks.
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
      "property float z\nelement face 60000\nproperty list uchar int vertex_indices\nend_header\n";
  for (float v : {0.f, 0.f, -5.f, 1.f, 0.f, -5.f, 0.f, 1.f, -5.f, 1.f, 1.f, -5.f})
    ply.append(reinterpret_cast<const char*>(&v), sizeof v);
  for (int f = 1; f <= 60000; ++f) {
    ply.push_back(3);
    const int32_t idx[3] = {0, f % 2 + 1, f == 50000 ? 7 : 3};
    ply.append(reinterpret_cast<const char*>(idx), sizeof idx);
  }
  dir.Write("big.ply", ply);
  r = RunCli("render " + dir.Write("mesh.json", head + R"({"type": "mesh", "file": "big.ply"}]})") +
             cli);
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("objects[0].file"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("face 50000"), std::string::npos) << r.output;

  EXPECT_EQ(placed_lines(), placed_before);
  r = RunCli(absl::StrCat("status --coordinator ", cluster_->coordinator()));
  EXPECT_NE(r.output.find("scene loaded (100000 elements)"), std::string::npos) << r.output;
}

TEST_F(SevenNodeCluster, NodeAskingForASlotOutsideTheTreeIsRefused) {
  const std::string cmd = absl::StrCat("timeout 10 ", TREERAY_BIN_DIR,
                                       "/treeray-node --listen 127.0.0.1:0 --coordinator ",
                                       cluster_->coordinator(), " --slot 9 2>&1");
  FILE* p = popen(cmd.c_str(), "r");
  std::string out;
  char buf[1024];
  while (size_t n = fread(buf, 1, sizeof buf, p)) out.append(buf, n);
  const int status = pclose(p);
  EXPECT_EQ(WEXITSTATUS(status), 2) << out;
  EXPECT_NE(out.find("slot 9"), std::string::npos) << out;
}

// A leaf that stops reading and answering for 1.5 s mid-frame (SIGSTOP;
// under the coordinator's 3 s poll deadline) delays the frame, and the
// frame then completes with the same image; what the others queued for it
// stayed within the camera's limit on rays in flight (2^16 packets,
// node/frame_tracer.cc). On loopback the kernel's socket buffers absorb
// most of such a stall, so the queues stay far below that limit; the
// limit itself is tested on the streams (peer_links_test.cc).
TEST_F(SevenNodeCluster, StalledNodeDelaysTheFrameButChangesNothing) {
  ScratchDir dir;
  const std::string args =
      absl::StrCat("render ", ScenePath("spheres.json"), " --width 400 --height 300 --mode return",
                   " --coordinator ", cluster_->coordinator());
  RunResult r = RunCli(args + " -o " + dir.path() + "/a.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const size_t log_before = cluster_->Log(7).size();
  auto render = std::async(std::launch::async, [&] {
    return RunCli(args + " -o " + dir.path() + "/b.f64 --stats " + dir.path() + "/b.json");
  });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (cluster_->Log(7).find("frame", log_before) == std::string::npos &&
         std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_NE(cluster_->Log(7).find("frame", log_before), std::string::npos)
      << "the frame never started";
  cluster_->Pause(7);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  cluster_->Resume(7);
  ASSERT_EQ(render.wait_for(std::chrono::seconds(60)), std::future_status::ready) << "render hangs";
  r = render.get();
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto a = ReadImage(dir.path() + "/a.f64");
  auto b = ReadImage(dir.path() + "/b.f64");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->pixels, b->pixels);
  std::ifstream sf(dir.path() + "/b.json");
  const nlohmann::json j = nlohmann::json::parse(sf);
  const uint64_t rays = j["rays"]["total"], queued = j["peak_queued_bytes"],
                 inbox = j["peak_inbox_packets"];
  EXPECT_GT(rays, 900000u / 4);
  // 2^16 packets in flight at <= 64 bytes each is 4 MiB; twice that for
  // the batches' framing and the returns.
  EXPECT_LE(queued, 8u << 20) << "of " << rays << " rays";
  EXPECT_LE(inbox, (1u << 15) + 7 * 1024);
  std::printf(
      "stalled 1.5 s: peak queued %llu bytes on a node's streams, peak inbox %llu packets, %llu "
      "rays\n",
      static_cast<unsigned long long>(queued), static_cast<unsigned long long>(inbox),
      static_cast<unsigned long long>(rays));
}

TEST(ClusterFailure, KilledNodeFailsTheRenderNamingItWithinTenSeconds) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(7, 1).ok());
  ScratchDir dir;
  // Long enough to be killed mid-frame: bunny at spp 64.
  auto render = std::async(std::launch::async, [&] {
    return RunCli(absl::StrCat("render ", ScenePath("bunny.json"), " -o ", dir.path(),
                               "/x.png --spp 64 --wait-for-node 2s --coordinator ",
                               cluster.coordinator()));
  });
  // Wait (bounded) until the frame runs at the camera's slot's neighbours.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (cluster.Log(4).find("frame") == std::string::npos &&
         std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_NE(cluster.Log(4).find("frame"), std::string::npos) << "the frame never started";
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto killed = std::chrono::steady_clock::now();
  cluster.Kill(4);
  ASSERT_EQ(render.wait_for(std::chrono::seconds(20)), std::future_status::ready) << "render hangs";
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  const RunResult r = render.get();
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("slot 4"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(cluster.node_address(4)), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("no spare or returning node came within 2s"), std::string::npos)
      << r.output;
  EXPECT_LT(seconds, 10.0);
  std::printf("render failed %.2f s after the kill: %s", seconds, r.output.c_str());
  EXPECT_TRUE(cluster.Stop()) << "a surviving daemon did not stop cleanly";
}

// A lost node costs its work, not the frame: a node SIGKILLed mid-frame is
// replaced (by a spare, or by itself restarted on another port), the tree
// refilled from the kept scene and the frame re-run; the image is the
// undisturbed one, bit for bit, and the CLI says what happened.
class LostNode : public ::testing::Test {
 protected:
  // A smaller frame under ThreadSanitizer, so that the kill still lands mid-frame
  // and the frame ends within the waits.
  static constexpr const char* kArgs = kSlowdown > 1
                                           ? " --width 160 --height 120 --spp 8 --mode return"
                                           : " --width 320 --height 240 --spp 24 --mode return";
  // Renders bunny to `out` through the cluster, nothing disturbed.
  static RunResult RenderUndisturbed(LocalCluster& cluster, const std::string& out) {
    return RunCli(absl::StrCat("render ", ScenePath("bunny.json"), kArgs, " -o ", out,
                               " --coordinator ", cluster.coordinator()));
  }
  // Renders bunny, and once node `victim`'s frame runs, calls `disturb`.
  RunResult RenderDisturbed(LocalCluster& cluster, int victim, const std::string& out,
                            const std::function<void()>& disturb) {
    const size_t log_before = cluster.Log(victim).size();
    auto render = std::async(std::launch::async, [&] {
      return RunCli(absl::StrCat("render ", ScenePath("bunny.json"), kArgs, " -o ", out,
                                 " --stats ", out, ".json --wait-for-node 20s --coordinator ",
                                 cluster.coordinator()));
    });
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (cluster.Log(victim).find("frame", log_before) == std::string::npos &&
           std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_NE(cluster.Log(victim).find("frame", log_before), std::string::npos)
        << "the frame never started";
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    disturb();
    if (render.wait_for(std::chrono::seconds(90 * kSlowdown)) != std::future_status::ready)
      return RunResult{-1, "render hangs"};
    return render.get();
  }
  static void ExpectSameImage(const std::string& a_path, const std::string& b_path) {
    auto a = ReadImage(a_path), b = ReadImage(b_path);
    ASSERT_TRUE(a.ok() && b.ok());
    auto diff = CompareImages(*a, *b, 0);
    ASSERT_TRUE(diff.ok()) << diff.status();
    EXPECT_EQ(diff->max_abs, 0.0);
  }
};

TEST_F(LostNode, SpareTakesTheSlotAndTheImageIsExact) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(7, 1).ok());
  auto spare = cluster.AddSpare();
  ASSERT_TRUE(spare.ok()) << spare.status();
  EXPECT_EQ(cluster.SlotOf(*spare), 0);
  RunResult r = RunCli(absl::StrCat("status --coordinator ", cluster.coordinator()));
  EXPECT_NE(r.output.find("spares: " + cluster.node_address(*spare)), std::string::npos)
      << r.output;
  ScratchDir dir;
  r = RenderUndisturbed(cluster, dir.path() + "/a.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto t0 = std::chrono::steady_clock::now();
  r = RenderDisturbed(cluster, 4, dir.path() + "/b.f64", [&] { cluster.Kill(4); });
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  EXPECT_NE(r.output.find("slot 4 lost at "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("refilled from spare " + cluster.node_address(*spare) + " in "),
            std::string::npos)
      << r.output;
  ExpectSameImage(dir.path() + "/a.f64", dir.path() + "/b.f64");
  std::ifstream sf(dir.path() + "/b.f64.json");
  const nlohmann::json j = nlohmann::json::parse(sf);
  ASSERT_EQ(j["events"].size(), 1u) << j["events"];
  // The spare says it holds slot 4 at its next heartbeat (5 s).
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(15);
  while (cluster.SlotOf(*spare) != 4 && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(cluster.SlotOf(*spare), 4) << cluster.Log(*spare);
  r = RunCli(absl::StrCat("status --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("7 of 7 slots registered"), std::string::npos) << r.output;
  std::printf("killed mid-frame, replaced by the spare; the render took %.2f s: %s", seconds,
              r.output.c_str());
  EXPECT_TRUE(cluster.Stop());
}

TEST_F(LostNode, TheSlotsOwnNodeReturningCompletesTheFrame) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  RunResult r = RenderUndisturbed(cluster, dir.path() + "/a.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = RenderDisturbed(cluster, 2, dir.path() + "/b.f64", [&] {
    cluster.Kill(2);
    std::this_thread::sleep_for(std::chrono::milliseconds(800));
    EXPECT_TRUE(cluster.Restart(2).ok());
  });
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  EXPECT_NE(r.output.find("slot 2 lost at "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("its node returned at " + cluster.node_address(2)), std::string::npos)
      << r.output;
  ExpectSameImage(dir.path() + "/a.f64", dir.path() + "/b.f64");
  EXPECT_TRUE(cluster.Stop());
}

// A coordinator that dies mid-frame fails that render cleanly (the CLI
// names it and exits 1, no hang); started again on its address it relearns
// its nodes from their heartbeats and renders the same image.
TEST_F(LostNode, ARestartedCoordinatorFailsTheRenderInFlightAndRelearnsItsNodes) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  RunResult r = RenderUndisturbed(cluster, dir.path() + "/a.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto t0 = std::chrono::steady_clock::now();
  r = RenderDisturbed(cluster, 1, dir.path() + "/b.f64",
                      [&] { EXPECT_TRUE(cluster.RestartCoordinator().ok()); });
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("coordinator " + cluster.coordinator()), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("TLS"), std::string::npos)
      << "no transport hint once the upload got through: " << r.output;
  EXPECT_LT(seconds, 20.0 * kSlowdown);
  const std::string failed = r.output;
  // Nodes heartbeat every 5 s and register again with the new coordinator.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  do {
    r = RunCli(absl::StrCat("status --coordinator ", cluster.coordinator()));
    if (r.output.find("3 of 3 slots registered") != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  } while (std::chrono::steady_clock::now() < until);
  ASSERT_NE(r.output.find("3 of 3 slots registered"), std::string::npos)
      << r.output << cluster.Log(0);
  r = RenderUndisturbed(cluster, dir.path() + "/c.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  ExpectSameImage(dir.path() + "/a.f64", dir.path() + "/c.f64");
  std::printf("the render in flight ended %.2f s after it began: %s", seconds, failed.c_str());
  EXPECT_TRUE(cluster.Stop());
}

TEST(ClusterFailure, RestartedNodeIsRefilledFromTheKeptScene) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  const std::string args =
      absl::StrCat("render ", ScenePath("cornell-obj.json"),
                   " --width 64 --height 48 --coordinator ", cluster.coordinator());
  RunResult r = RunCli(args + " -o " + dir.path() + "/a.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  cluster.Kill(2);
  r = RunCli(args + " -o " + dir.path() + "/b.f64 --wait-for-node 1s");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("slot 2"), std::string::npos) << r.output;
  // The same slot comes back empty (another port); the coordinator still
  // holds the scene and places it again before the frame.
  ASSERT_TRUE(cluster.Restart(2).ok());
  r = RunCli(args + " -o " + dir.path() + "/c.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto a = ReadImage(dir.path() + "/a.f64"), c = ReadImage(dir.path() + "/c.f64");
  ASSERT_TRUE(a.ok() && c.ok());
  auto diff = CompareImages(*a, *c, 1e-5);
  ASSERT_TRUE(diff.ok());
  EXPECT_EQ(diff->max_abs, 0.0);
  EXPECT_NE(cluster.Log(0).find("slot 2 re-registered"), std::string::npos) << cluster.Log(0);
  EXPECT_TRUE(cluster.Stop());
}

// Frames that ask for work balance (`--balance_rounds` against a cluster
// sets RenderRequest.balance_work) place the scene again over the daemons
// after them; every frame is the one-slot frame bit for bit, and the tree
// still holds every element once with its copies equal to their sources.
TEST(ClusterBalance, FramesThatBalanceWorkPlaceAgainAndChangeNoImage) {
  LocalCluster cluster;
  // Rays cross slots (ancestors' copies), and each asking frame places.
  cluster.SetCoordinatorArgs({"--whole_copies=false", "--balance_min_gain=0"});
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  const std::string args = absl::StrCat("render ", ScenePath("spheres.json"),
                                        " --width 64 --height 48 --balance_rounds 1 --coordinator ",
                                        cluster.coordinator());
  auto local = ::treeray::testing::RenderProjectScene("spheres.json", 64, 48,
                                                      RecursionMode::kAccumulate, 0, 1);
  ASSERT_TRUE(local.ok()) << local.status();
  ASSERT_TRUE(WriteImage(local->image, dir.path() + "/local.f64").ok());
  auto embedded = ReadImage(dir.path() + "/local.f64");
  ASSERT_TRUE(embedded.ok()) << embedded.status();
  for (int frame = 0; frame < 3; ++frame) {
    SCOPED_TRACE(frame);
    const std::string out = absl::StrCat(dir.path(), "/", frame, ".f64");
    const RunResult r = RunCli(args + " -o " + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    auto remote = ReadImage(out);
    ASSERT_TRUE(remote.ok()) << remote.status();
    auto diff = CompareImages(*remote, *embedded, 0);
    ASSERT_TRUE(diff.ok()) << diff.status();
    EXPECT_EQ(diff->max_abs, 0);
  }
  EXPECT_NE(cluster.Log(0).find("work balance: placed again"), std::string::npos) << cluster.Log(0);
  const RunResult check =
      RunCli(absl::StrCat("status --check --coordinator ", cluster.coordinator()));
  EXPECT_EQ(check.exit_code, 0) << check.output;
  EXPECT_TRUE(cluster.Stop());
}

// Capacity is memory: a node that cannot hold its share fails placement
// naming its slot and the shortfall, before any frame and leaving nothing
// placed (the same node with room then renders the scene); a cluster that
// cannot hold the scene at all fails before anything moves.
TEST(ClusterCapacity, ShareBeyondANodesMemoryFailsPlacementNamingTheSlot) {
  LocalCluster cluster;
  cluster.SetNodeArgs(2, {"--memory", "1M"});
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  const std::string args =
      absl::StrCat("render ", ScenePath("bunny.json"), " --width 48 --height 36 --coordinator ",
                   cluster.coordinator());
  RunResult r = RunCli(args + " -o " + dir.path() + "/a.f64");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("slot 2"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("does not fit"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("bytes short"), std::string::npos) << r.output;
  EXPECT_EQ(cluster.Log(0).find("frame"), std::string::npos) << cluster.Log(0);
  cluster.SetNodeArgs(2, {});
  ASSERT_TRUE(cluster.Restart(2).ok());
  r = RunCli(args + " -o " + dir.path() + "/b.f64");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(cluster.Stop());
}

// The root too: its share is weighed before anything moves, and the
// message names it, the bytes it needs and the bytes --memory gives it.
TEST(ClusterCapacity, ARootThatCannotHoldItsShareIsRefusedBeforeAnythingMoves) {
  LocalCluster cluster;
  cluster.SetNodeArgs(1, {"--memory", "3M"});
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  const RunResult r =
      RunCli(absl::StrCat("render ", ScenePath("bunny.json"), " --width 48 --height 36 -o ",
                          dir.path(), "/a.f64 --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("slot 1"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("does not fit"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("--memory 3145728"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("stopped taking"), std::string::npos) << r.output;
  for (int k = 1; k <= 3; ++k)
    EXPECT_EQ(cluster.Log(k).find("placed:"), std::string::npos) << cluster.Log(k);
  EXPECT_TRUE(cluster.Stop());
}

TEST(ClusterCapacity, SceneBeyondTheClustersMemoryFailsBeforePlacement) {
  LocalCluster cluster;
  for (int k = 1; k <= 3; ++k) cluster.SetNodeArgs(k, {"--memory", "6M"});
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  RunResult r = RunCli(absl::StrCat("render ", ScenePath("bunny.json"), " -o ", dir.path(),
                                    "/a.f64 --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("does not fit the cluster"), std::string::npos) << r.output;
  // Each node's 6M less its window (768K) and a slot's fixed 4M.
  EXPECT_NE(r.output.find("3932160 for them together"), std::string::npos) << r.output;
  for (int k = 1; k <= 3; ++k)
    EXPECT_EQ(cluster.Log(k).find("placed:"), std::string::npos) << cluster.Log(k);
  EXPECT_TRUE(cluster.Stop());
}

}  // namespace
}  // namespace treeray
