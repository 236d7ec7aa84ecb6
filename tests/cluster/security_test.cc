// The cluster's ports secured and limited, as separate processes on
// 127.0.0.1: TLS with client certificates between daemons (mTLS), the
// coordinator's token, what a plaintext client or node meets at a TLS
// port, and the coordinator's limits on uploads and renders. The test CA
// comes from deploy/make-certs.sh, as a user's would.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <future>
#include <thread>

#include "absl/strings/str_cat.h"
#include "cluster/scene_wire.h"
#include "cluster/transport.h"
#include "common/http_server.h"
#include "common/image.h"
#include "proto/cluster.grpc.pb.h"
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

// A process's resident set in bytes, from the kernel.
uint64_t ResidentBytes(int pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stoull(line.substr(6)) * 1024;
  return 0;
}

struct UploadFile {
  std::string name, data;
};

// The main file (`main_name`, `main`) and the files given, each in one
// chunk, as a hostile client may send them; stops when the server has
// ended the stream. Then the server's answer.
template <typename Writer>
grpc::Status SendChunks(Writer& writer, const std::string& main_name, const std::string& main,
                        const std::vector<UploadFile>& files) {
  wire::FileChunk chunk;
  chunk.set_path(main_name);
  chunk.set_is_scene(true);
  chunk.set_data(main);
  bool open = writer.Write(chunk);
  for (const UploadFile& f : files) {
    if (!open) break;
    chunk.set_path(f.name);
    chunk.set_is_scene(false);
    chunk.set_data(f.data);
    open = writer.Write(chunk);
  }
  writer.WritesDone();
  return writer.Finish();
}

std::unique_ptr<wire::CoordinatorService::Stub> RawStub(const std::string& coordinator) {
  return wire::CoordinatorService::NewStub(
      grpc::CreateChannel(coordinator, grpc::InsecureChannelCredentials()));
}

// An upload from a raw gRPC client, not the CLI.
grpc::Status RawUpload(const std::string& coordinator, const std::string& scene_json,
                       const std::vector<UploadFile>& files) {
  auto stub = RawStub(coordinator);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60 * kSlowdown));
  wire::SceneInfo info;
  return SendChunks(*stub->UploadScene(&ctx, &info), "scene.json", scene_json, files);
}

// A small scene of a sphere and, as objects[1], an object of `type`
// ("mesh", "gltf") naming `file`.
std::string SceneNaming(const std::string& type, const std::string& file) {
  return absl::StrCat(
      R"({"image": {"width": 16, "height": 16}, "camera": {"position": [0, 0.1, 0.3], "look_at": [0, 0.1, 0], "vfov_deg": 40},
    "lights": [{"type": "point", "position": [0, 1, 1], "color": [1, 1, 1]}],
    "objects": [{"type": "sphere", "center": [0, 0, -5], "radius": 1},
                {"type": ")",
      type, R"(", "file": ")", file, R"("}]})");
}
std::string MeshScene(const std::string& file) { return SceneNaming("mesh", file); }
std::string ModelScene(const std::string& file) { return SceneNaming("gltf", file); }

// An upload reads only what it carried (issue 27): an existing absolute
// PLY on the coordinator's disk, ".." names and names it never sent are
// refused before anything is parsed, naming the JSON path and no path of
// the coordinator's; 100k fresh names are cut off early, the coordinator's
// memory barely moving; the cluster renders on afterwards.
TEST(ClusterSecurity, AnUploadReadsOnlyWhatItCarried) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(1, 1).ok()) << cluster.Log(0);
  const std::string bunny = ScenePath("meshes/bun_zipper_res4.ply");
  std::string ply;
  {
    std::ifstream in(bunny, std::ios::binary);
    ASSERT_TRUE(in) << bunny;
    ply.assign(std::istreambuf_iterator<char>(in), {});
  }
  ASSERT_EQ(bunny.front(), '/');
  const std::string tmp = std::filesystem::temp_directory_path().string();
  auto expect_refused = [&](const grpc::Status& st, const std::string& says) {
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find(says), std::string::npos) << st.error_message();
    EXPECT_EQ(st.error_message().find("treeray-upload"), std::string::npos) << st.error_message();
    EXPECT_EQ(st.error_message().find(tmp + "/"), std::string::npos) << st.error_message();
  };
  // The coordinator's own file, not sent; then sent under that name.
  expect_refused(RawUpload(cluster.coordinator(), MeshScene(bunny), {}),
                 "objects[1].file: \"" + bunny);
  expect_refused(RawUpload(cluster.coordinator(), MeshScene(bunny), {{bunny, ply}}),
                 "an absolute path");
  for (const std::string name : {"../bunny.ply", "meshes/../../bunny.ply", "a/../b.ply"}) {
    expect_refused(RawUpload(cluster.coordinator(), MeshScene(name), {}), "objects[1].file");
    expect_refused(RawUpload(cluster.coordinator(), MeshScene(name), {{name, ply}}), "\"..\"");
  }
  // Relative and plain, but never sent: nothing of the coordinator's disk
  // is read (a file of that name may well lie beside it).
  expect_refused(RawUpload(cluster.coordinator(), MeshScene("bun_zipper_res4.ply"), {}),
                 "objects[1].file: \"bun_zipper_res4.ply\" was not sent with the upload");
  // Carried: it renders.
  const grpc::Status carried =
      RawUpload(cluster.coordinator(), MeshScene("m/b.ply"), {{"m/b.ply", ply}});
  EXPECT_TRUE(carried.ok()) << carried.error_code() << " " << carried.error_message();
  // An edit of that scene: a mesh it did not carry is refused; a broken one
  // it carried is named as sent, not where the coordinator keeps it.
  auto edit = [&](const std::string& file, const std::vector<UploadFile>& files) {
    auto stub = RawStub(cluster.coordinator());
    grpc::ClientContext ctx;
    wire::EditSummary summary;
    return SendChunks(
        *stub->EditScene(&ctx, &summary), "edits.json",
        absl::StrCat(
            R"({"edits": [{"op": "insert", "objects": [{"type": "mesh", "name": "extra", "file": ")",
            file, R"("}]}]})"),
        files);
  };
  expect_refused(edit(bunny, {}), "was not sent");
  expect_refused(edit("broken.ply", {{"broken.ply", "ply\nformat nonsense\n"}}), "broken.ply");

  // 100k fresh names of 2 KB with no data: refused at the bound on names,
  // and the coordinator's resident set stays within a few MB.
  const uint64_t before = ResidentBytes(cluster.CoordinatorPid());
  std::vector<UploadFile> many;
  many.reserve(100000);
  for (int i = 0; i < 100000; ++i)
    many.push_back({absl::StrCat(i, "-", std::string(2048, 'n'), ".ply"), ""});
  const grpc::Status flood = RawUpload(cluster.coordinator(), MeshScene("0.ply"), many);
  EXPECT_EQ(flood.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << flood.error_message();
  EXPECT_NE(flood.error_message().find("bytes of file names"), std::string::npos)
      << flood.error_message();
  const uint64_t after = ResidentBytes(cluster.CoordinatorPid());
#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
  // (A sanitizer's allocator keeps what is freed in quarantine: its
  // resident set says nothing of what the coordinator holds.)
  EXPECT_LT(after, before + (uint64_t{8} << 20)) << before << " -> " << after;
#endif
  std::printf("coordinator resident set before / after 100k fresh names: %.1f / %.1f MB\n",
              before / 1e6, after / 1e6);

  ScratchDir dir;
  const RunResult r =
      RunCli(absl::StrCat("render ", ScenePath("cornell.json"), " --width 16 --height 16 -o ",
                          dir.path(), "/after.f64 --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  EXPECT_TRUE(cluster.Stop());
}

// A glTF of one triangle whose buffer is the file `uri`, and its bytes.
std::string TriangleGltf(const std::string& uri) {
  return absl::StrCat(
      R"({"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
    "bufferViews": [{"buffer": 0, "byteLength": 36}],
    "buffers": [{"byteLength": 36, "uri": ")",
      uri, R"("}]})");
}
std::string TriangleBuffer() {
  const float p[9] = {0, 0, -1, 1, 0, -1, 0, 1, -1};
  return std::string(reinterpret_cast<const char*>(p), sizeof p);
}

// A model's side files go by the same rules as meshes, from a raw gRPC
// client: a buffer named by an absolute path or a path out of the scene's
// folder is refused, one the upload did not carry is not read from the
// coordinator's disk, and one it carried renders.
TEST(ClusterSecurity, AModelReadsOnlyTheSideFilesItsUploadCarried) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(1, 1).ok()) << cluster.Log(0);
  const std::string tmp = std::filesystem::temp_directory_path().string();
  const std::string buffer = TriangleBuffer();
  auto refused = [&](const std::string& uri, const std::vector<UploadFile>& extra,
                     const std::string& says) {
    std::vector<UploadFile> files = {{"m/model.gltf", TriangleGltf(uri)}};
    files.insert(files.end(), extra.begin(), extra.end());
    const grpc::Status st = RawUpload(cluster.coordinator(), ModelScene("m/model.gltf"), files);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << uri << ": " << st.error_message();
    EXPECT_NE(st.error_message().find("objects[1].file"), std::string::npos) << st.error_message();
    EXPECT_NE(st.error_message().find(says), std::string::npos) << st.error_message();
    EXPECT_EQ(st.error_message().find(tmp + "/"), std::string::npos) << st.error_message();
  };
  // The coordinator's own files, by absolute name or out of the folder.
  refused("/etc/passwd", {}, "must be a relative name");
  refused("../../etc/passwd", {}, "leaves the scene's folder");
  refused("../../x.bin", {{"x.bin", buffer}}, "leaves the scene's folder");
  // Plain and relative, but not sent.
  refused("b.bin", {}, "\"m/b.bin\" was not sent with the upload");
  // Carried beside the model: it renders.
  const grpc::Status carried =
      RawUpload(cluster.coordinator(), ModelScene("m/model.gltf"),
                {{"m/model.gltf", TriangleGltf("b.bin")}, {"m/b.bin", buffer}});
  EXPECT_TRUE(carried.ok()) << carried.error_code() << " " << carried.error_message();
  ScratchDir dir;
  const RunResult r = RunCli(
      absl::StrCat("render -o ", dir.path(), "/m.f64 --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  EXPECT_NE(r.output.find("2 elements"), std::string::npos) << r.output;
  EXPECT_TRUE(cluster.Stop());
}

TEST(ClusterSecurity, TlsAndTokenOnEveryPort) {
  ScratchDir dir;
  const std::string certs = dir.path() + "/certs";
  const RunResult made =
      RunShell(absl::StrCat("bash ", TREERAY_SOURCE_DIR, "/deploy/make-certs.sh ", certs));
  ASSERT_EQ(made.exit_code, 0) << made.output;
  const std::vector<std::string> tls = {"--tls-cert", certs + "/daemon.pem",
                                        "--tls-key",  certs + "/daemon.key",
                                        "--tls-ca",   certs + "/ca.pem"};
  LocalCluster cluster;
  std::vector<std::string> coordinator_args = tls;
  coordinator_args.insert(coordinator_args.end(), {"--token-file", certs + "/token"});
  cluster.SetCoordinatorArgs(coordinator_args);
  for (int k = 1; k <= 3; ++k)
    cluster.SetNodeArgs(k, tls);  // nodes register with their certificate
  ASSERT_TRUE(cluster.Start(3, 1).ok()) << cluster.Log(0);

  const std::string render =
      absl::StrCat("render ", ScenePath("cornell-obj.json"), " --width 64 --height 48 -o ",
                   dir.path(), "/remote.f64 --coordinator ", cluster.coordinator());
  const std::string ca = " --tls-ca " + certs + "/ca.pem";
  RunResult r = RunCli(render + ca + " --token-file " + certs + "/token");
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  auto local = ::treeray::testing::RenderProjectScene("cornell-obj.json", 64, 48,
                                                      RecursionMode::kAccumulate, 0, 1);
  ASSERT_TRUE(local.ok()) << local.status();
  ASSERT_TRUE(WriteImage(local->image, dir.path() + "/local.f64").ok());
  auto a = ReadImage(dir.path() + "/remote.f64"), b = ReadImage(dir.path() + "/local.f64");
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
  r = RunCli(absl::StrCat("health ", node, " --tls-cert ", certs, "/daemon.pem --tls-key ", certs,
                          "/daemon.key", ca));
  EXPECT_EQ(r.exit_code, 0) << r.output;

  // A plaintext node cannot join: it says why and keeps trying.
  t0 = std::chrono::steady_clock::now();
  r = RunShell(absl::StrCat("timeout 3 ", TREERAY_BIN_DIR,
                            "/treeray-node --listen 127.0.0.1:0 --threads 1 --coordinator ",
                            cluster.coordinator()));
  EXPECT_NE(r.output.find("TLS"), std::string::npos) << r.output;
  r = RunCli(absl::StrCat("status --coordinator ", cluster.coordinator(), ca, " --token-file ",
                          certs, "/token"));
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
  RunResult r = RunCli(absl::StrCat("render ", ScenePath("spheres.json"), " -o ", dir.path(),
                                    "/s.f64 --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(
      r.output.find("more than 16384 bytes with the files' names (the coordinator's --max-upload)"),
      std::string::npos)
      << r.output;

  // One render at a time here: a second, while the first runs, is refused.
  const std::string scene = ScenePath("cornell.json");
  auto first = std::async(std::launch::async, [&] {
    const int size = kSlowdown > 1 ? 96 : 240;  // long enough to overlap the second
    return RunCli(absl::StrCat("render ", scene, " --width ", size, " --height ", size,
                               " --spp 4 -o ", dir.path(), "/a.f64 --coordinator ",
                               cluster.coordinator()));
  });
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (cluster.Log(1).find("frame") == std::string::npos &&
         std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  r = RunCli(absl::StrCat("render ", scene, " --width 8 --height 8 -o ", dir.path(),
                          "/b.f64 --coordinator ", cluster.coordinator()));
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("already running or waiting (the coordinator's --max-renders)"),
            std::string::npos)
      << r.output;
  ASSERT_EQ(first.wait_for(std::chrono::seconds(60 * kSlowdown)), std::future_status::ready);
  r = first.get();
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(cluster.Stop());
}

// The address a daemon logged after `marker` ("metrics at http://").
std::string AddressAfter(const std::string& log, const std::string& marker) {
  const size_t at = log.find(marker);
  if (at == std::string::npos) return "";
  const size_t from = at + marker.size();
  return log.substr(from, log.find_first_of("/ \n", from) - from);
}

// Every NodeService method called from a raw client, the token set or not:
// each status, in method order.
std::vector<std::pair<std::string, grpc::StatusCode>> CallEveryNodeMethod(
    const std::string& node, const std::string& token) {
  auto stub =
      wire::NodeService::NewStub(grpc::CreateChannel(node, grpc::InsecureChannelCredentials()));
  std::vector<std::pair<std::string, grpc::StatusCode>> out;
  auto context = [&token](grpc::ClientContext& ctx) {
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10 * kSlowdown));
    if (!token.empty()) ctx.AddMetadata(kTokenMetadata, "Bearer " + token);
  };
  wire::Empty empty;
  {
    grpc::ClientContext ctx;
    context(ctx);
    wire::NodeConfig config;  // well-formed: slot 1 of 1, one material
    config.set_slot(1);
    config.set_slot_count(1);
    config.add_peers(node);
    config.add_materials();
    out.emplace_back("Configure", stub->Configure(&ctx, config, &empty).error_code());
  }
  {
    grpc::ClientContext ctx;
    context(ctx);
    wire::PlaceReply reply;
    auto w = stub->Place(&ctx, &reply);
    w->WritesDone();
    out.emplace_back("Place", w->Finish().error_code());
  }
  auto unary = [&](const std::string& name, auto call) {
    grpc::ClientContext ctx;
    context(ctx);
    out.emplace_back(name, call(ctx).error_code());
  };
  unary("StartFrame",
        [&](grpc::ClientContext& c) { return stub->StartFrame(&c, wire::FrameSetup(), &empty); });
  unary("Poll", [&](grpc::ClientContext& c) {
    wire::FrameState st;
    return stub->Poll(&c, wire::FrameQuery(), &st);
  });
  {
    grpc::ClientContext ctx;
    context(ctx);
    auto r = stub->CollectFrame(&ctx, wire::FrameQuery());
    wire::FrameOutput o;
    while (r->Read(&o)) {
    }
    out.emplace_back("CollectFrame", r->Finish().error_code());
  }
  unary("AbortFrame",
        [&](grpc::ClientContext& c) { return stub->AbortFrame(&c, wire::FrameQuery(), &empty); });
  unary("GetStatus", [&](grpc::ClientContext& c) {
    wire::NodeStatus st;
    return stub->GetStatus(&c, wire::Empty(), &st);
  });
  unary("Edit", [&](grpc::ClientContext& c) {
    wire::EditReply r;
    return stub->Edit(&c, wire::EditBatch(), &r);
  });
  unary("Extreme", [&](grpc::ClientContext& c) {
    wire::ExtremeReply r;
    return stub->Extreme(&c, wire::ExtremeRequest(), &r);
  });
  unary("Inspect", [&](grpc::ClientContext& c) {
    wire::NodeStatus st;
    return stub->Inspect(&c, wire::Empty(), &st);
  });
  // A client stream of one message: `open` starts it, its reply kept by the caller.
  auto writes_one = [&](const std::string& name, auto open, const auto& message) {
    grpc::ClientContext ctx;
    context(ctx);
    auto w = open(ctx);
    w->Write(message);
    w->WritesDone();
    out.emplace_back(name, w->Finish().error_code());
  };
  wire::CopyReply copy_reply;
  wire::CopyBatch head;
  head.set_revision(1);
  writes_one(
      "TakeCopies", [&](grpc::ClientContext& c) { return stub->TakeCopies(&c, &copy_reply); },
      head);
  {
    grpc::ClientContext ctx;
    context(ctx);
    wire::SetRequest request;
    request.set_revision(1);
    auto r = stub->ReadSet(&ctx, request);
    wire::CopyBatch b;
    while (r->Read(&b)) {
    }
    out.emplace_back("ReadSet", r->Finish().error_code());
  }
  {
    grpc::ClientContext ctx;
    context(ctx);
    wire::ExchangeSummary summary;
    auto w = stub->Exchange(&ctx, &summary);
    w->WritesDone();
    out.emplace_back("Exchange", w->Finish().error_code());
  }
  unary("NeedTextures", [&](grpc::ClientContext& c) {
    wire::TextureNeeds needs;
    return stub->NeedTextures(&c, wire::TextureQuery(), &needs);
  });
  wire::TextureNeeds put_reply;
  wire::TextureChunk chunk;  // one texel of texture 0
  chunk.set_width(1);
  chunk.set_height(1);
  chunk.set_texels(std::string(3, '\x7f'));
  writes_one(
      "PutTextures", [&](grpc::ClientContext& c) { return stub->PutTextures(&c, &put_reply); },
      chunk);
  return out;
}

// Issue 27: with --token-file on every daemon (no TLS), each node method
// refuses a caller without the token; with the token but not the
// coordinator's key, Configure and Place still refuse; /metrics and the web
// view bind loopback by default and ask for the token; the image is the
// same before and after, bit for bit.
TEST(ClusterSecurity, NodePortsAskForTheTokenAndTheCoordinatorsKey) {
  ScratchDir dir;
  const std::string token = "node-ports-token-0123456789";
  { std::ofstream(dir.path() + "/token") << token << "\n"; }
  const std::vector<std::string> with_token = {"--token-file", dir.path() + "/token"};
  LocalCluster cluster;
  std::vector<std::string> coordinator_args = with_token;
  coordinator_args.insert(coordinator_args.end(), {"--http", "0"});
  cluster.SetCoordinatorArgs(coordinator_args);
  for (int k = 1; k <= 3; ++k) {
    std::vector<std::string> node_args = with_token;
    node_args.insert(node_args.end(), {"--metrics", ":0"});
    cluster.SetNodeArgs(k, node_args);
  }
  ASSERT_TRUE(cluster.Start(3, 1).ok()) << cluster.Log(0);
  const std::string render =
      absl::StrCat("render ", ScenePath("cornell.json"), " --width 48 --height 36 --coordinator ",
                   cluster.coordinator(), " --token-file ", dir.path(), "/token -o ");
  RunResult r = RunCli(render + dir.path() + "/before.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);

  for (const auto& [method, code] : CallEveryNodeMethod(cluster.node_address(2), ""))
    EXPECT_EQ(code, grpc::StatusCode::UNAUTHENTICATED) << method;
  for (const auto& [method, code] : CallEveryNodeMethod(cluster.node_address(2), "wrong-" + token))
    EXPECT_EQ(code, grpc::StatusCode::UNAUTHENTICATED) << method;
  // The token but not the key: nothing that changes the share, or reads
  // it out, goes through.
  for (const auto& [method, code] : CallEveryNodeMethod(cluster.node_address(2), token)) {
    if (method == "Configure" || method == "Place" || method == "TakeCopies" ||
        method == "ReadSet" || method == "NeedTextures" || method == "PutTextures") {
      EXPECT_EQ(code, grpc::StatusCode::PERMISSION_DENIED) << method;
    }
    EXPECT_NE(code, grpc::StatusCode::UNAUTHENTICATED) << method;
    // Past the token, each call meets the node's own checks: no frame, an
    // edit without its key, a status (which is allowed).
    if (method == "GetStatus" || method == "Inspect") {
      EXPECT_EQ(code, grpc::StatusCode::OK) << method;
    }
  }

  // HTTP: loopback unless told, and the token asked for.
  for (int k = 0; k <= 1; ++k) {
    const std::string at = k == 0 ? AddressAfter(cluster.Log(0), "web view at http://")
                                  : AddressAfter(cluster.Log(1), "metrics at http://");
    ASSERT_EQ(at.rfind("127.0.0.1:", 0), 0u) << at;
    auto anyone = HttpGet(at, "/metrics");
    ASSERT_TRUE(anyone.ok()) << anyone.status();
    EXPECT_EQ(anyone->status, 401) << at;
    EXPECT_EQ(anyone->body.find("treeray_"), std::string::npos);
    auto wrong = HttpGet(at, "/metrics", 5000, "wrong");
    ASSERT_TRUE(wrong.ok());
    EXPECT_EQ(wrong->status, 401);
    auto scraper = HttpGet(at, "/metrics", 5000, token);
    ASSERT_TRUE(scraper.ok()) << scraper.status();
    EXPECT_EQ(scraper->status, 200) << at;
    EXPECT_NE(scraper->body.find("treeray_"), std::string::npos);
  }

  r = RunCli(render + dir.path() + "/after.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  auto a = ReadImage(dir.path() + "/before.f64"), b = ReadImage(dir.path() + "/after.f64");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->pixels, b->pixels) << "the refused calls changed the image";
  EXPECT_TRUE(cluster.Stop());
}

// Without a token, a second well-formed Configure or Place from outside a
// running cluster is refused (the coordinator's key), and the next image
// is the one before, bit for bit.
TEST(ClusterSecurity, AStrayConfigureOrPlaceChangesNothing) {
  ScratchDir dir;
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(3, 1).ok()) << cluster.Log(0);
  const std::string render =
      absl::StrCat("render ", ScenePath("cornell.json"), " --width 48 --height 36 --coordinator ",
                   cluster.coordinator(), " -o ");
  RunResult r = RunCli(render + dir.path() + "/before.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  for (int k = 1; k <= 3; ++k) {
    auto stub = wire::NodeService::NewStub(
        grpc::CreateChannel(cluster.node_address(k), grpc::InsecureChannelCredentials()));
    for (const bool guess_key : {false, true}) {
      grpc::ClientContext ctx;
      if (guess_key) AddClusterKey(ctx, 1);
      wire::NodeConfig config;
      config.set_slot(static_cast<uint32_t>(k));
      config.set_slot_count(3);
      for (int p = 1; p <= 3; ++p) config.add_peers(cluster.node_address(p));
      config.add_materials();
      config.set_element_count(1);
      wire::Empty empty;
      EXPECT_EQ(stub->Configure(&ctx, config, &empty).error_code(),
                grpc::StatusCode::PERMISSION_DENIED)
          << k;
    }
    grpc::ClientContext ctx;
    wire::PlaceReply reply;
    auto w = stub->Place(&ctx, &reply);
    ElementBatchWriter batch;
    Element e;
    e.kind = ElementKind::kSphere;
    e.v[0] = Vec3(0, 0, -3);
    e.radius = 1;
    batch.Add(0, e);
    w->Write(batch.Take());
    w->WritesDone();
    EXPECT_EQ(w->Finish().error_code(), grpc::StatusCode::PERMISSION_DENIED) << k;
  }
  r = RunCli(render + dir.path() + "/after.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output << cluster.Log(0);
  auto a = ReadImage(dir.path() + "/before.f64"), b = ReadImage(dir.path() + "/after.f64");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->pixels, b->pixels) << "a stray call changed the image";
  EXPECT_TRUE(cluster.Stop());
}

}  // namespace
}  // namespace treeray
