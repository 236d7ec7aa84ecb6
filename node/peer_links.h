// The gRPC side of the ray protocol: ExchangeReceiver takes one peer's
// stream of batches to a slot, validates them and hands them on; PeerLinks is
// one sending worker's set of long-lived streams to its slot's peers, with
// a batch per destination that is written when full or flushed.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "node/wire.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class ExchangeReceiver {
 public:
  using Deliver = std::function<void(Slot self, std::vector<RayPacket>, std::vector<ReturnPacket>)>;
  // Called with the number of packets dropped and why (naming the peer).
  using Reject = std::function<void(size_t packets, const absl::Status& why)>;

  ExchangeReceiver(Slot self, WireLimits limits, Deliver deliver, Reject reject);
  // Runs until the peer ends the stream; thread-safe (one call per stream).
  grpc::Status Receive(grpc::ServerReader<wire::RayBatch>* reader, wire::ExchangeSummary* summary) const;

 private:
  const Slot self_;
  const WireLimits limits_;
  Deliver deliver_;
  Reject reject_;
};

struct LinkTraffic {
  uint64_t ray_packets = 0, ray_bytes = 0;
  uint64_t return_packets = 0, return_bytes = 0;
  void Add(const LinkTraffic& o) {
    ray_packets += o.ray_packets;
    ray_bytes += o.ray_bytes;
    return_packets += o.return_packets;
    return_bytes += o.return_bytes;
  }
  bool Empty() const { return ray_packets + return_packets == 0; }
};

class PeerLinks {
 public:
  static constexpr int kBatchPackets = 1024;
  // stub(k) gives slot k's NodeService stub; `traffic` (n + 1 entries) is
  // indexed by destination slot.
  PeerLinks(Slot self, Slot n, std::function<wire::NodeService::Stub*(Slot)> stub,
            std::vector<LinkTraffic>* traffic, RecursionMode mode = RecursionMode::kReturn);
  ~PeerLinks();

  void Add(Slot to, const RayPacket& p);
  void Add(Slot to, const ReturnPacket& p);
  // Writes every partly filled batch.
  absl::Status FlushAll();
  // Ends every stream and collects its status.
  absl::Status Close();

 private:
  struct Stream {
    std::unique_ptr<grpc::ClientContext> ctx;
    wire::ExchangeSummary summary;
    std::unique_ptr<grpc::ClientWriter<wire::RayBatch>> writer;
  };
  wire::RayBatch& Batch(Slot to);
  absl::Status Write(Slot to, wire::RayBatch& batch);

  const Slot self_;
  const Slot n_;
  const RecursionMode mode_;
  std::function<wire::NodeService::Stub*(Slot)> stub_;
  std::vector<LinkTraffic>* traffic_;
  absl::flat_hash_map<Slot, wire::RayBatch> batches_;  // by destination
  // By destination; boxed, since gRPC keeps pointers to the context and
  // the summary for the stream's life.
  absl::flat_hash_map<Slot, std::unique_ptr<Stream>> streams_;
  absl::Status error_;
};

}  // namespace treeray
