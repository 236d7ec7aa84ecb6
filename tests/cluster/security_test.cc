// The cluster's ports secured and limited, as separate processes on
// 127.0.0.1: TLS with client certificates between daemons (mTLS), the
// coordinator's token, what a plaintext client or node meets at a TLS
// port, and the coordinator's limits on uploads and renders. The test CA
// comes from deploy/make-certs.sh, as a user's would.
#include <gtest/gtest.h>

#include <stdlib.h>

#include <chrono>
#include <future>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/image.h"
#include "tests/testing/local_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::kSlowdown;
using ::treeray::testing::LocalCluster;
using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::RunShell;
using ::treeray::testing::ScenePath;
using ::treeray::testing::ScratchDir;

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

TEST(ClusterSecurity, TlsAndTokenOnEveryPort) {
  ScratchDir dir;
  const std::string certs = dir.path() + "/certs";
  const RunResult made = RunShell(absl::StrCat("bash ", TREERAY_SOURCE_DIR, "/deploy/make-certs.sh ", certs));
  ASSERT_EQ(made.exit_code, 0) << made.output;
  const std::vector<std::string> tls = {"--tls-cert", certs + "/daemon.pem", "--tls-key", certs + "/daemon.key",
                                        "--tls-ca", certs + "/ca.pem"};
  LocalCluster cluster;
  std::vector<std::string> coordinator_args = tls;
  coordinator_args.insert(coordinator_args.end(), {"--token-file", certs + "/token"});
  cluster.SetCoordinatorArgs(coordinator_args);
  for (int k = 1; k <= 3; ++k) cluster.SetNodeArgs(k, tls);  // nodes register with their certificate
  ASSERT_TRUE(cluster.Start(3, 1).ok()) << cluster.Log(0);

  const std::string render = absl::StrCat("render ", ScenePath("cornell-obj.json"), " --width 64 --height 48 -o ",
                                          dir.path(), "/remote.pfm --coordinator ", cluster.coordinator());
  const std::string ca = " --tls-ca " + certs + "/ca.pem";
  RunResult r = RunCli(render + ca + " --token-file " + certs + "/token");
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  auto local = ::treeray::testing::RenderProjectScene("cornell-obj.json", 64, 48, RecursionMode::kAccumulate, 0, 1);
  ASSERT_TRUE(local.ok()) << local.status();
  ASSERT_TRUE(WriteImage(local->image, dir.path() + "/local.pfm").ok());
  auto a = ReadImage(dir.path() + "/remote.pfm"), b = ReadImage(dir.path() + "/local.pfm");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->pixels, b->pixels) << "the TLS cluster renders another image";

  // No token, a wrong one (from the environment): unauthenticated, exit 1.
  r = RunCli(render + ca);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("unauthenticated: no token was sent"), std::string::npos) << r.output;
  setenv("TREERAY_TOKEN", "not-the-token", 1);
  r = RunCli(absl::StrCat("status --coordinator ", cluster.coordinator(), ca));
  unsetenv("TREERAY_TOKEN");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("unauthenticated: wrong token"), std::string::npos) << r.output;

  // Plaintext against the TLS coordinator: fails within seconds, naming TLS.
  auto t0 = std::chrono::steady_clock::now();
  r = RunCli(render + " --token-file " + certs + "/token");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("TLS"), std::string::npos) << r.output;
  EXPECT_LT(SecondsSince(t0), 5.0);

  // A node's port wants a client certificate from the CA: the CA alone
  // (a CLI's) is refused, plaintext too; the daemons' certificate passes.
  const std::string node = cluster.node_address(2);
  EXPECT_EQ(RunCli("health " + node + ca).exit_code, 1);
  r = RunCli("health " + node);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("TLS"), std::string::npos) << r.output;
  r = RunCli(absl::StrCat("health ", node, " --tls-cert ", certs, "/daemon.pem --tls-key ", certs, "/daemon.key", ca));
  EXPECT_EQ(r.exit_code, 0) << r.output;

  // A plaintext node cannot join: it says why and keeps trying.
  t0 = std::chrono::steady_clock::now();
  r = RunShell(absl::StrCat("timeout 3 ", TREERAY_BIN_DIR, "/treeray-node --listen 127.0.0.1:0 --threads 1 --coordinator ",
                            cluster.coordinator()));
  EXPECT_NE(r.output.find("TLS"), std::string::npos) << r.output;
  r = RunCli(absl::StrCat("status --coordinator ", cluster.coordinator(), ca, " --token-file ", certs, "/token"));
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("3 of 3 slots registered"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("spares:"), std::string::npos) << r.output;
  EXPECT_TRUE(cluster.Stop());
}

TEST(ClusterLimits, UploadsAndRendersAreBounded) {
  LocalCluster cluster;
  cluster.SetCoordinatorArgs({"--max-upload", "16K", "--max-renders", "1"});
  ASSERT_TRUE(cluster.Start(3, 1).ok()) << cluster.Log(0);
  ScratchDir dir;
  // spheres.json is 24 KB: over the limit, refused naming it.
  RunResult r = RunCli(absl::StrCat("render ", ScenePath("spheres.json"), " -o ", dir.path(), "/s.pfm --coordinator ",
                                    cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("more than 16384 bytes (the coordinator's --max-upload)"), std::string::npos) << r.output;

  // One render at a time here: a second, while the first runs, is refused.
  const std::string scene = ScenePath("cornell.json");
  auto first = std::async(std::launch::async, [&] {
    const int size = kSlowdown > 1 ? 96 : 240;  // long enough to overlap the second
    return RunCli(absl::StrCat("render ", scene, " --width ", size, " --height ", size, " --spp 4 -o ", dir.path(),
                               "/a.pfm --coordinator ", cluster.coordinator()));
  });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (cluster.Log(1).find("frame") == std::string::npos && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  r = RunCli(absl::StrCat("render ", scene, " --width 8 --height 8 -o ", dir.path(), "/b.pfm --coordinator ",
                          cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("already running or waiting (the coordinator's --max-renders)"), std::string::npos)
      << r.output;
  ASSERT_EQ(first.wait_for(std::chrono::seconds(60 * kSlowdown)), std::future_status::ready);
  r = first.get();
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(cluster.Stop());
}

}  // namespace
}  // namespace treeray
