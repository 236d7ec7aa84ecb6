// The gRPC side of the ray protocol: batches over a real (in-process)
// callback stream reach the receiving slot only when they pass validation,
// and a receiver without room stops reading, so the batches wait at the
// sender (where the camera's node sees them and stops issuing).
#include "node/peer_links.h"

#include <gtest/gtest.h>

#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"

namespace treeray {
namespace {

RayPacket Ray(uint32_t pixel) {
  RayPacket p;
  p.ray.type = RayType::kReflected;  // a primary would need the frame's camera
  p.ray.pixel = pixel;
  p.ray.dir = Vec3(0, 0, 1);
  return p;
}

// Slot 2's sink: counts what arrives; with `full`, it has no room.
class CountingSink final : public PacketSink {
 public:
  void Deliver(DecodedBatch b) override {
    absl::MutexLock lock(&mu);
    EXPECT_GE(b.from, 1u);
    delivered += b.rays.size() + b.returns.size();
    ++batches;
  }
  void Reject(size_t packets, const absl::Status& why) override {
    absl::MutexLock lock(&mu);
    rejected += packets;
    reasons.push_back(std::string(why.message()));
  }
  bool RoomOrWait(std::function<void()> resume) override {
    absl::MutexLock lock(&mu);
    if (!full) return true;
    paused.push_back(std::move(resume));
    return false;
  }
  void Open() {
    std::vector<std::function<void()>> r;
    {
      absl::MutexLock lock(&mu);
      full = false;
      r.swap(paused);
    }
    for (auto& f : r) f();
  }
  absl::Mutex mu;
  bool full = false;
  size_t delivered = 0, rejected = 0, batches = 0;
  std::vector<std::string> reasons;
  std::vector<std::function<void()>> paused;
};

class ReceivingService final
    : public wire::NodeService::WithCallbackMethod_Exchange<wire::NodeService::Service> {
 public:
  explicit ReceivingService(ExchangeReceiver* receiver) : receiver_(receiver) {}
  grpc::ServerReadReactor<wire::RayBatch>* Exchange(grpc::CallbackServerContext*,
                                                    wire::ExchangeSummary* summary) override {
    return receiver_->NewReader(summary, nullptr);
  }

 private:
  ExchangeReceiver* receiver_;
};

class PeerLinksTest : public ::testing::Test {
 protected:
  void SetUp() override {
    WireLimits lim{3, 100, 10, 5};
    lim.mode = RecursionMode::kAccumulate;
    receiver_ = std::make_unique<ExchangeReceiver>(2, lim, &sink_);
    service_ = std::make_unique<ReceivingService>(receiver_.get());
    grpc::ServerBuilder builder;
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    stub_ = wire::NodeService::NewStub(server_->InProcessChannel(grpc::ChannelArguments()));
  }
  void TearDown() override { server_->Shutdown(); }

  CountingSink sink_;
  std::unique_ptr<ExchangeReceiver> receiver_;
  std::unique_ptr<ReceivingService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<wire::NodeService::Stub> stub_;
};

TEST_F(PeerLinksTest, WorkersShareOneStreamPerPeer) {
  PeerLinks links1(1, 3, [this](Slot) { return stub_.get(); });
  PeerLinks links3(3, 3, [this](Slot) { return stub_.get(); });
  std::vector<LinkTraffic> a(4), b(4), c(4);
  LinkBuffers w1(1, 3, RecursionMode::kAccumulate, links1, &a);
  LinkBuffers w2(1, 3, RecursionMode::kAccumulate, links1, &b);  // a second worker of slot 1
  LinkBuffers w3(3, 3, RecursionMode::kAccumulate, links3, &c);
  for (uint32_t i = 0; i < 2 * LinkBuffers::kBatchPackets + 5; ++i) w1.Add(2, Ray(i % 100));
  for (uint32_t i = 0; i < 7; ++i) w2.Add(2, Ray(i));
  w3.Add(2, ReturnPacket{{2, 7}, Vec3(0.5), 4});
  ASSERT_TRUE(w1.FlushAll().ok());
  ASSERT_TRUE(w2.FlushAll().ok());
  ASSERT_TRUE(w3.FlushAll().ok());
  ASSERT_TRUE(links1.Close().ok());
  ASSERT_TRUE(links3.Close().ok());
  absl::MutexLock lock(&sink_.mu);
  EXPECT_EQ(sink_.delivered, 2u * LinkBuffers::kBatchPackets + 5 + 7 + 1);
  EXPECT_EQ(sink_.batches, 5u);  // 2 full + 1 partial, 1 of worker 2, 1 of slot 3
  EXPECT_EQ(sink_.rejected, 0u);
  EXPECT_EQ(a[2].ray_packets, 2u * LinkBuffers::kBatchPackets + 5);
  EXPECT_EQ(c[2].return_packets, 1u);
  EXPECT_GT(a[2].ray_bytes, 0u);
  EXPECT_EQ(links1.queued_bytes(), 0u);
}

TEST_F(PeerLinksTest, BadBatchesAreRejectedNamingThePeerAndRecord) {
  PeerLinks links(1, 3, [this](Slot) { return stub_.get(); });
  BatchWriter unknown_sender(9, 2, RecursionMode::kAccumulate);
  unknown_sender.Add(Ray(1));
  ASSERT_TRUE(links.Send(unknown_sender.Take()).ok());
  BatchWriter nan_ray(1, 2, RecursionMode::kAccumulate);
  nan_ray.Add(Ray(1));
  RayPacket bad = Ray(2);
  bad.ray.origin.x = NAN;
  nan_ray.Add(bad);
  ASSERT_TRUE(links.Send(nan_ray.Take()).ok());
  BatchWriter good(1, 2, RecursionMode::kAccumulate);
  good.Add(Ray(5));
  ASSERT_TRUE(links.Send(good.Take()).ok());
  ASSERT_TRUE(links.Close().ok());
  absl::MutexLock lock(&sink_.mu);
  EXPECT_EQ(sink_.delivered, 1u);  // only the good batch
  EXPECT_EQ(sink_.rejected, 3u);
  ASSERT_EQ(sink_.reasons.size(), 2u);
  EXPECT_NE(sink_.reasons[0].find("from slot 9"), std::string::npos) << sink_.reasons[0];
  EXPECT_NE(sink_.reasons[1].find("rays[1]"), std::string::npos) << sink_.reasons[1];
  EXPECT_NE(sink_.reasons[1].find("slot 2"), std::string::npos) << sink_.reasons[1];
}

// A receiver with no room reads one batch and no more: the rest wait on
// the sender's queue, counted there, until the receiver has room again.
TEST_F(PeerLinksTest, AFullReceiverPushesBackOnItsSender) {
  {
    absl::MutexLock lock(&sink_.mu);
    sink_.full = true;
  }
  PeerLinks links(1, 3, [this](Slot) { return stub_.get(); });
  uint64_t batch_bytes = 0;
  constexpr int kBatches = 40;
  for (int i = 0; i < kBatches; ++i) {
    BatchWriter w(1, 2, RecursionMode::kAccumulate);
    for (int k = 0; k < 256; ++k) w.Add(Ray(k % 100));
    batch_bytes = w.bytes();
    ASSERT_TRUE(links.Send(w.Take()).ok());
  }
  // Bounded wait for the stream to settle: the receiver holds at most one
  // batch (plus what the transport buffers), the sender the rest.
  for (int i = 0; i < 100 && links.queued_bytes() > (kBatches - 4) * batch_bytes; ++i)
    absl::SleepFor(absl::Milliseconds(10));
  absl::SleepFor(absl::Milliseconds(50));
  {
    absl::MutexLock lock(&sink_.mu);
    EXPECT_LE(sink_.batches, 3u);
  }
  EXPECT_GE(links.queued_bytes(), (kBatches - 4) * batch_bytes);
  sink_.Open();
  ASSERT_TRUE(links.Close().ok());
  absl::MutexLock lock(&sink_.mu);
  EXPECT_EQ(sink_.batches, static_cast<size_t>(kBatches));
  EXPECT_EQ(links.queued_bytes(), 0u);
  EXPECT_GE(links.peak_queued_bytes(), (kBatches - 4) * batch_bytes);
}

}  // namespace
}  // namespace treeray
