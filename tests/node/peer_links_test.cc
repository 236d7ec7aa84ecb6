// The gRPC side of the ray protocol: batches over a real (in-process)
// stream reach the receiving slot only when they pass validation.
#include "node/peer_links.h"

#include <gtest/gtest.h>

#include "absl/synchronization/mutex.h"

namespace treeray {
namespace {

RayPacket Ray(uint32_t pixel) {
  RayPacket p;
  p.ray.type = RayType::kReflected;  // a primary would need the frame's camera
  p.ray.pixel = pixel;
  p.ray.dir = Vec3(0, 0, 1);
  return p;
}

// A node service that only receives rays, for slot 2.
class ReceivingService final : public wire::NodeService::Service {
 public:
  explicit ReceivingService(ExchangeReceiver receiver) : receiver_(std::move(receiver)) {}
  grpc::Status Exchange(grpc::ServerContext*, grpc::ServerReader<wire::RayBatch>* reader,
                        wire::ExchangeSummary* summary) override {
    return receiver_.Receive(reader, summary);
  }

 private:
  ExchangeReceiver receiver_;
};

class PeerLinksTest : public ::testing::Test {
 protected:
  void SetUp() override {
    service_ = std::make_unique<ReceivingService>(ExchangeReceiver(
        2, WireLimits{3, 100, 10, 5},
        [this](Slot self, std::vector<RayPacket> rays, std::vector<ReturnPacket> returns) {
          absl::MutexLock lock(&mu_);
          EXPECT_EQ(self, 2u);
          delivered_ += rays.size() + returns.size();
        },
        [this](size_t packets, const absl::Status& why) {
          absl::MutexLock lock(&mu_);
          rejected_ += packets;
          reasons_.push_back(std::string(why.message()));
        }));
    grpc::ServerBuilder builder;
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    stub_ = wire::NodeService::NewStub(server_->InProcessChannel(grpc::ChannelArguments()));
  }
  void TearDown() override { server_->Shutdown(); }

  std::unique_ptr<ReceivingService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<wire::NodeService::Stub> stub_;
  absl::Mutex mu_;
  size_t delivered_ = 0, rejected_ = 0;
  std::vector<std::string> reasons_;
};

TEST_F(PeerLinksTest, BatchesArriveOverTheStream) {
  std::vector<LinkTraffic> from1(4), from3(4);
  PeerLinks links1(1, 3, [this](Slot) { return stub_.get(); }, &from1);
  PeerLinks links3(3, 3, [this](Slot) { return stub_.get(); }, &from3);
  for (uint32_t i = 0; i < 2 * PeerLinks::kBatchPackets + 5; ++i) links1.Add(2, Ray(i % 100));
  links3.Add(2, ReturnPacket{{2, 7}, Vec3(0.5), 4});
  ASSERT_TRUE(links1.Close().ok());
  ASSERT_TRUE(links3.Close().ok());
  absl::MutexLock lock(&mu_);
  EXPECT_EQ(delivered_, 2u * PeerLinks::kBatchPackets + 6);
  EXPECT_EQ(rejected_, 0u);
  EXPECT_EQ(from1[2].ray_packets, 2u * PeerLinks::kBatchPackets + 5);
  EXPECT_EQ(from3[2].return_packets, 1u);
  EXPECT_GT(from1[2].ray_bytes, 0u);
}

TEST_F(PeerLinksTest, BadBatchesAreRejectedNamingThePeer) {
  grpc::ClientContext ctx;
  wire::ExchangeSummary summary;
  auto writer = stub_->Exchange(&ctx, &summary);
  wire::RayBatch unknown_sender;
  unknown_sender.set_from_slot(9);
  unknown_sender.set_to_slot(2);
  ToWire(Ray(1), *unknown_sender.add_rays());
  ASSERT_TRUE(writer->Write(unknown_sender));
  wire::RayBatch nan_ray;
  nan_ray.set_from_slot(1);
  nan_ray.set_to_slot(2);
  ToWire(Ray(1), *nan_ray.add_rays());
  ToWire(Ray(2), *nan_ray.add_rays());
  nan_ray.mutable_rays(1)->set_ox(NAN);
  ASSERT_TRUE(writer->Write(nan_ray));
  wire::RayBatch good;
  good.set_from_slot(3);
  good.set_to_slot(2);
  ToWire(Ray(5), *good.add_rays());
  ASSERT_TRUE(writer->Write(good));
  writer->WritesDone();
  ASSERT_TRUE(writer->Finish().ok());
  EXPECT_EQ(summary.batches(), 3u);
  EXPECT_EQ(summary.rejected(), 3u);
  absl::MutexLock lock(&mu_);
  EXPECT_EQ(delivered_, 1u);  // only the good batch
  EXPECT_EQ(rejected_, 3u);
  ASSERT_EQ(reasons_.size(), 2u);
  EXPECT_NE(reasons_[0].find("from slot 9"), std::string::npos) << reasons_[0];
  EXPECT_NE(reasons_[1].find("rays[1]"), std::string::npos) << reasons_[1];
  EXPECT_NE(reasons_[1].find("slot 2"), std::string::npos) << reasons_[1];
}

}  // namespace
}  // namespace treeray
