// Trust nothing on the wire, as separate processes: garbage on every port
// of a running cluster (raw bytes, HTTP/2 with garbage after its preface,
// gRPC calls to every method with bytes that are no message, and ray
// batches and uploads of random content) leaves every daemon healthy and
// the next render bit-identical to the one before. Seeded and bounded.
#include <arpa/inet.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <random>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/notification.h"
#include "common/image.h"
#include "node/node_service.h"
#include "proto/cluster.grpc.pb.h"
#include "tests/testing/local_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::LocalCluster;
using ::treeray::testing::RunCli;
using ::treeray::testing::RunResult;
using ::treeray::testing::ScenePath;
using ::treeray::testing::ScratchDir;

std::string RandomBytes(std::mt19937_64& rng, size_t max) {
  std::string s(std::uniform_int_distribution<size_t>(0, max)(rng), '\0');
  for (char& c : s) c = static_cast<char>(rng());
  return s;
}

// Connects to HOST:PORT on loopback, writes `bytes`, reads what comes
// for a moment, closes.
void SendRaw(const std::string& address, const std::string& bytes) {
  const size_t colon = address.rfind(':');
  int port = 0;
  ASSERT_TRUE(absl::SimpleAtoi(address.substr(colon + 1), &port));
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  timeval tv{0, 200000};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  inet_pton(AF_INET, "127.0.0.1", &a.sin_addr);
  if (connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    (void)!write(fd, bytes.data(), bytes.size());
    char buf[256];
    (void)!read(fd, buf, sizeof buf);
  }
  close(fd);
}

// Calls `method` with `bytes` as the request, whatever it expects.
grpc::Status CallGeneric(grpc::GenericStub& stub, const std::string& method,
                         const std::string& bytes) {
  grpc::Slice slice(bytes);
  grpc::ByteBuffer request(&slice, 1), response;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  absl::Notification done;
  grpc::Status status;
  stub.UnaryCall(&ctx, method, grpc::StubOptions(), &request, &response, [&](grpc::Status s) {
    status = std::move(s);
    done.Notify();
  });
  done.WaitForNotification();
  return status;
}

TEST(Garbage, OnEveryPortLeavesTheClusterHealthyAndItsImagesUnchanged) {
  LocalCluster cluster;
  ASSERT_TRUE(cluster.Start(3, 1).ok());
  ScratchDir dir;
  const std::string render =
      absl::StrCat("render ", ScenePath("cornell-obj.json"),
                   " --width 64 --height 48 --mode return --coordinator ", cluster.coordinator());
  RunResult r = RunCli(render + " -o " + dir.path() + "/before.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;

  std::mt19937_64 rng(20261217);
  std::vector<std::string> ports = {cluster.coordinator()};
  for (int k = 1; k <= 3; ++k) ports.push_back(cluster.node_address(k));
  const std::string preface = "PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n";
  const std::vector<std::string> node_methods = {
      "Configure", "Place",    "StartFrame", "Poll",    "CollectFrame", "AbortFrame",
      "GetStatus", "Exchange", "Edit",       "Extreme", "Inspect"};
  const std::vector<std::string> coordinator_methods = {"Register", "UploadScene", "Render",
                                                        "Status",   "EditScene",   "InspectTree"};
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  size_t raw = 0, calls = 0, batches = 0, uploads = 0;
  for (int round = 0; round < 30 && std::chrono::steady_clock::now() < until; ++round) {
    for (size_t p = 0; p < ports.size(); ++p) {
      SendRaw(ports[p], RandomBytes(rng, 4096));
      SendRaw(ports[p], preface + RandomBytes(rng, 4096));
      raw += 2;
      auto channel = TcpChannels()(ports[p]);
      grpc::GenericStub generic(channel);
      const bool coordinator = p == 0;
      for (const std::string& m : coordinator ? coordinator_methods : node_methods) {
        // Placement, configuration and registration change the cluster
        // when they parse: garbage for them is bytes that cannot (a
        // length-delimited field running past the end).
        const bool changes = m == "Configure" || m == "Place" || m == "Register";
        const std::string bytes =
            changes ? std::string("\x22\x7f", 2) + RandomBytes(rng, 100) : RandomBytes(rng, 512);
        (void)CallGeneric(
            generic,
            absl::StrCat("/treeray.wire.", coordinator ? "CoordinatorService/" : "NodeService/", m),
            bytes);
        ++calls;
      }
      if (coordinator) {
        // An upload of random files: refused, the scene held before stays.
        auto stub = wire::CoordinatorService::NewStub(channel);
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
        wire::SceneInfo info;
        auto writer = stub->UploadScene(&ctx, &info);
        for (int i = 0; i < 3; ++i) {
          wire::FileChunk chunk;
          chunk.set_is_scene(i == 0 || rng() % 2 == 0);
          chunk.set_path(absl::StrCat("f", rng() % 1000,
                                      rng() % 2 ? ".ply" : ".obj"));  // a string field: UTF-8
          chunk.set_data(RandomBytes(rng, 2048));
          writer->Write(chunk);
        }
        writer->WritesDone();
        EXPECT_FALSE(writer->Finish().ok());
        ++uploads;
      } else {
        // Ray batches of random records, with the counts and slots
        // sometimes right: each is refused whole, naming the sender.
        auto stub = wire::NodeService::NewStub(channel);
        grpc::ClientContext ctx;
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
        wire::ExchangeSummary summary;
        auto writer = stub->Exchange(&ctx, &summary);
        for (int i = 0; i < 4; ++i) {
          wire::RayBatch b;
          b.set_from_slot(static_cast<uint32_t>(rng() % 5));
          b.set_to_slot(rng() % 2 ? static_cast<uint32_t>(p) : static_cast<uint32_t>(rng() % 5));
          b.set_ray_count(static_cast<uint32_t>(rng() % 64));
          b.set_return_count(static_cast<uint32_t>(rng() % 64));
          b.set_records(RandomBytes(rng, 4096));
          writer->Write(b);
          ++batches;
        }
        writer->WritesDone();
        (void)writer->Finish();
      }
    }
  }
  std::printf(
      "sent %zu raw garbage connections, %zu garbage calls, %zu random ray batches, %zu random "
      "uploads\n",
      raw, calls, batches, uploads);
  // A well-formed edit that would remove real elements, without the
  // placement's key: refused, nothing removed.
  for (int k = 1; k <= 3; ++k) {
    auto stub = wire::NodeService::NewStub(TcpChannels()(cluster.node_address(k)));
    wire::EditBatch edit;
    for (uint32_t id = 0; id < 8; ++id) {
      wire::ElementRemoval& rm = *edit.add_removals();
      rm.set_id(id);
      rm.mutable_box()->mutable_lo()->set_x(-1e30);
      rm.mutable_box()->mutable_hi()->set_x(1e30);
    }
    edit.set_edit_key(rng() | 1);
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    wire::EditReply reply;
    const grpc::Status st = stub->Edit(&ctx, edit, &reply);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::PERMISSION_DENIED) << st.error_message();
  }

  for (const std::string& p : ports) {
    r = RunCli("health " + p);
    EXPECT_EQ(r.exit_code, 0) << p << ": " << r.output;
  }
  r = RunCli("status --coordinator " + cluster.coordinator());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = RunCli(render + " -o " + dir.path() + "/after.f64");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto a = ReadImage(dir.path() + "/before.f64"), b = ReadImage(dir.path() + "/after.f64");
  ASSERT_TRUE(a.ok() && b.ok());
  auto diff = CompareImages(*a, *b, 0);
  ASSERT_TRUE(diff.ok()) << diff.status();
  EXPECT_EQ(diff->max_abs, 0.0) << r.output << cluster.Log(0) << cluster.Log(1) << cluster.Log(2)
                                << cluster.Log(3);
  EXPECT_TRUE(cluster.Stop()) << "a daemon did not survive the garbage";
}

}  // namespace
}  // namespace treeray
