#include "node/peer_links.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "node/grpc_status.h"

namespace treeray {

ExchangeReceiver::ExchangeReceiver(Slot self, WireLimits limits, Deliver deliver, Reject reject)
    : self_(self), limits_(limits), deliver_(std::move(deliver)), reject_(std::move(reject)) {}

grpc::Status ExchangeReceiver::Receive(grpc::ServerReader<wire::RayBatch>* reader,
                                       wire::ExchangeSummary* summary) const {
  wire::RayBatch batch;
  while (reader->Read(&batch)) {
    summary->set_batches(summary->batches() + 1);
    const size_t packets = static_cast<size_t>(batch.rays_size() + batch.returns_size());
    if (absl::Status st = ValidateBatch(batch, self_, limits_); !st.ok()) {
      // Logged here, where the peer is known; the batch is not trusted.
      std::fprintf(stderr, "treeray: slot %u: rejected %zu packets: %s\n", self_, packets,
                   std::string(st.message()).c_str());
      summary->set_rejected(summary->rejected() + packets);
      reject_(packets, absl::InvalidArgumentError(absl::StrCat("slot ", self_, ": ", st.message())));
      continue;
    }
    std::vector<RayPacket> rays;
    std::vector<ReturnPacket> returns;
    rays.reserve(batch.rays_size());
    returns.reserve(batch.returns_size());
    for (const wire::Ray& r : batch.rays()) rays.push_back(*FromWire(r, limits_));  // validated above
    for (const wire::Return& r : batch.returns()) returns.push_back(*FromWire(r, limits_));
    deliver_(self_, std::move(rays), std::move(returns));
  }
  return grpc::Status::OK;
}

PeerLinks::PeerLinks(Slot self, Slot n, std::function<wire::NodeService::Stub*(Slot)> stub,
                     std::vector<LinkTraffic>* traffic, RecursionMode mode)
    : self_(self), n_(n), mode_(mode), stub_(std::move(stub)), traffic_(traffic) {}

PeerLinks::~PeerLinks() { (void)Close(); }

wire::RayBatch& PeerLinks::Batch(Slot to) {
  wire::RayBatch& b = batches_[to];
  b.set_from_slot(self_);
  b.set_to_slot(to);
  return b;
}

void PeerLinks::Add(Slot to, const RayPacket& p) {
  wire::RayBatch& b = Batch(to);
  ToWire(p, *b.add_rays(), mode_);
  if (b.rays_size() + b.returns_size() >= kBatchPackets) error_.Update(Write(to, b));
}

void PeerLinks::Add(Slot to, const ReturnPacket& p) {
  wire::RayBatch& b = Batch(to);
  ToWire(p, *b.add_returns());
  if (b.rays_size() + b.returns_size() >= kBatchPackets) error_.Update(Write(to, b));
}

absl::Status PeerLinks::Write(Slot to, wire::RayBatch& b) {
  if (b.rays_size() + b.returns_size() == 0) return absl::OkStatus();
  if (!error_.ok()) {  // a broken link stays broken; what it carried is lost
    b.clear_rays();
    b.clear_returns();
    return error_;
  }
  std::unique_ptr<Stream>& slot_stream = streams_[to];
  if (!slot_stream) slot_stream = std::make_unique<Stream>();
  Stream& s = *slot_stream;
  if (!s.writer) {
    wire::NodeService::Stub* stub = stub_(to);
    if (stub == nullptr) return absl::UnavailableError(absl::StrCat("slot ", self_, ": no channel to slot ", to));
    s.ctx = std::make_unique<grpc::ClientContext>();
    s.writer = stub->Exchange(s.ctx.get(), &s.summary);
  }
  // Per-packet sizes for the figures: what each packet adds to the batch.
  LinkTraffic& t = (*traffic_)[to];
  for (const wire::Ray& r : b.rays()) {
    ++t.ray_packets;
    t.ray_bytes += r.ByteSizeLong();
  }
  for (const wire::Return& r : b.returns()) {
    ++t.return_packets;
    t.return_bytes += r.ByteSizeLong();
  }
  const bool ok = s.writer->Write(b);
  b.clear_rays();
  b.clear_returns();
  if (!ok) return absl::UnavailableError(absl::StrCat("stream from slot ", self_, " to slot ", to, " broke"));
  return absl::OkStatus();
}

absl::Status PeerLinks::FlushAll() {
  for (auto& [to, b] : batches_) error_.Update(Write(to, b));
  return error_;
}

absl::Status PeerLinks::Close() {
  error_.Update(FlushAll());
  for (auto& [to, s] : streams_) {
    if (!s->writer) continue;
    s->writer->WritesDone();
    const grpc::Status st = s->writer->Finish();
    if (!st.ok())
      error_.Update(absl::Status(ToAbsl(st).code(), absl::StrCat("stream to slot ", to, ": ", st.error_message())));
    s->writer.reset();
  }
  return error_;
}

}  // namespace treeray
