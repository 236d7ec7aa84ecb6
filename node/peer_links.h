// The gRPC side of the ray protocol, on gRPC's callback API: a node's
// PeerLinks hold one long-lived Exchange stream to each peer it sends to,
// shared by all its workers (each worker batches in its own LinkBuffers);
// ExchangeReceiver turns one peer's incoming stream into decoded packets
// for the slot, reading on only while the slot's inbox has room, so a
// full receiver pushes back through HTTP/2 flow control on its senders.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "cluster/frame_counters.h"
#include "cluster/ray_wire.h"
#include "common/cpu_time.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

// Where a receiving slot's packets go, and whether it has room for more.
class PacketSink {
 public:
  virtual ~PacketSink() = default;
  virtual void Deliver(DecodedBatch batch) = 0;
  // A batch failed validation (`packets` of them lost), naming the peer.
  virtual void Reject(size_t packets, const absl::Status& why) = 0;
  // True when the reader may read on now; otherwise false, and `resume`
  // is called exactly once when there is room again (or the slot closes).
  virtual bool RoomOrWait(std::function<void()> resume) = 0;
};

class ExchangeReceiver {
 public:
  ExchangeReceiver(Slot self, WireLimits limits, PacketSink* sink);
  // The reactor for one incoming stream; gRPC owns it until it is done,
  // and it holds `keep_alive` (what owns this receiver and the sink) so long.
  grpc::ServerReadReactor<wire::RayBatch>* NewReader(wire::ExchangeSummary* summary,
                                                     std::shared_ptr<const void> keep_alive);
  // Validates one batch and hands it to the sink (or rejects it).
  void Accept(const wire::RayBatch& batch, wire::ExchangeSummary& summary) const;
  // Thread CPU its readers spent validating and handing on.
  double cpu_seconds() const { return cpu_.seconds(); }

 private:
  class Reader;
  const Slot self_;
  const WireLimits limits_;
  PacketSink* sink_;
  mutable CpuMeter cpu_;
};

// One node's streams to its peers for one frame; thread-safe.
class PeerLinks {
 public:
  // stub(k) gives slot k's NodeService stub.
  PeerLinks(Slot self, Slot n, std::function<wire::NodeService::Stub*(Slot)> stub);
  ~PeerLinks();
  PeerLinks(const PeerLinks&) = delete;
  PeerLinks& operator=(const PeerLinks&) = delete;

  // Queues a batch on the stream to its slot (opened on first use). A
  // broken stream stays broken: what it carried is lost, and the error
  // names the slots.
  absl::Status Send(wire::RayBatch batch);
  // Ends every stream once what it has queued is written, and collects
  // their statuses.
  absl::Status Close();
  // Bytes queued for writing on all streams now, and at most so far.
  uint64_t queued_bytes() const { return queued_bytes_.load(std::memory_order_relaxed); }
  uint64_t peak_queued_bytes() const { return peak_queued_bytes_.load(std::memory_order_relaxed); }
  // Thread CPU of the streams' write callbacks (each starts the next write).
  double cpu_seconds() const { return cpu_.seconds(); }

 private:
  class Stream;
  void Queued(uint64_t bytes);
  void Dequeued(uint64_t bytes);
  const Slot self_;
  const Slot n_;
  std::function<wire::NodeService::Stub*(Slot)> stub_;
  std::atomic<uint64_t> queued_bytes_{0}, peak_queued_bytes_{0};
  CpuMeter cpu_;
  absl::Mutex mu_;
  std::vector<std::unique_ptr<Stream>> streams_ ABSL_GUARDED_BY(mu_);  // index = slot
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
};

// One worker's batches by destination, sent on the node's PeerLinks when
// full or flushed; `traffic` (n + 1 entries, by destination) counts what
// each packet added.
class LinkBuffers {
 public:
  static constexpr int kBatchPackets = 1024;
  LinkBuffers(Slot self, Slot n, RecursionMode mode, PeerLinks& links,
              std::vector<LinkTraffic>* traffic);

  void Add(Slot to, const RayPacket& p);
  void Add(Slot to, const ReturnPacket& p);
  // Sends every partly filled batch; the first error so far.
  absl::Status FlushAll();
  absl::Status error() const { return error_; }

 private:
  // The batch to `to`, noted as pending when it is empty.
  BatchWriter& WriterFor(Slot to);
  void SendIfFull(Slot to);
  const Slot self_;
  const RecursionMode mode_;
  PeerLinks& links_;
  std::vector<LinkTraffic>* traffic_;
  std::vector<std::unique_ptr<BatchWriter>> writers_;  // index = slot, made on first use
  std::vector<Slot> pending_;                          // slots with a partly filled batch
  absl::Status error_;
};

}  // namespace treeray
