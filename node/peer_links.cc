#include "node/peer_links.h"

#include <algorithm>
#include <cstdio>
#include <deque>

#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"
#include "common/tsan_handoff.h"

namespace treeray {

// One incoming stream: reads a batch, hands it on, and reads the next only
// when the sink has room (else when it says so).
class ExchangeReceiver::Reader final : public grpc::ServerReadReactor<wire::RayBatch> {
 public:
  Reader(const ExchangeReceiver* receiver, wire::ExchangeSummary* summary,
         std::shared_ptr<const void> keep_alive)
      : receiver_(receiver), summary_(summary), keep_alive_(std::move(keep_alive)) {
    Read();
  }
  void OnReadDone(bool ok) override {
    HandoffAcquire(this);
    if (!ok) {  // the peer ended the stream (or it broke)
      HandoffRelease(this);
      GrpcStartScope grpc_start;
      Finish(grpc::Status::OK);
      return;
    }
    {
      CpuMeter::CallbackScope cpu(receiver_->cpu_);
      receiver_->Accept(batch_, *summary_);
      batch_.Clear();
    }
    if (receiver_->sink_->RoomOrWait([this] { Read(); })) Read();
  }
  void OnDone() override {
    HandoffAcquire(this);
    delete this;
  }

 private:
  void Read() {
    HandoffRelease(this);
    GrpcStartScope grpc_start;
    StartRead(&batch_);
  }
  const ExchangeReceiver* receiver_;
  wire::ExchangeSummary* summary_;
  std::shared_ptr<const void> keep_alive_;
  wire::RayBatch batch_;
};

ExchangeReceiver::ExchangeReceiver(Slot self, WireLimits limits, PacketSink* sink)
    : self_(self), limits_(limits), sink_(sink) {}

grpc::ServerReadReactor<wire::RayBatch>* ExchangeReceiver::NewReader(
    wire::ExchangeSummary* summary, std::shared_ptr<const void> keep_alive) {
  return new Reader(this, summary, std::move(keep_alive));
}

void ExchangeReceiver::Accept(const wire::RayBatch& batch, wire::ExchangeSummary& summary) const {
  summary.set_batches(summary.batches() + 1);
  auto decoded = DecodeBatch(batch, self_, limits_);
  if (!decoded.ok()) {
    // Logged here, where the peer is known; the batch is not trusted.
    const size_t packets = static_cast<size_t>(batch.ray_count()) + batch.return_count();
    std::fprintf(stderr, "treeray: slot %u: rejected %zu packets: %s\n", self_, packets,
                 std::string(decoded.status().message()).c_str());
    summary.set_rejected(summary.rejected() + packets);
    sink_->Reject(packets, absl::InvalidArgumentError(
                               absl::StrCat("slot ", self_, ": ", decoded.status().message())));
    return;
  }
  sink_->Deliver(*std::move(decoded));
}

// One outgoing stream: batches are queued by any worker and written one at
// a time by the reactor; Close ends it once the queue is empty.
class PeerLinks::Stream final : public grpc::ClientWriteReactor<wire::RayBatch> {
 public:
  Stream(PeerLinks* links, Slot to, wire::NodeService::Stub* stub) : links_(links), to_(to) {
    HandoffRelease(this);
    GrpcStartScope grpc_start;
    stub->async()->Exchange(&ctx_, &summary_, this);
    // Workers start writes from outside the reactor's callbacks: the hold
    // keeps OnDone (and the call's end) from coming before Close says no
    // more will start, even when the peer is gone.
    AddHold();
    StartCall();
  }

  absl::Status Send(wire::RayBatch b) {
    const uint64_t bytes = b.records().size();
    {
      absl::MutexLock lock(&mu_);
      if (done_ || failed_ || closing_) return Broken();
      if (writing_) {
        queue_.push_back(std::move(b));
        links_->Queued(bytes);
        return absl::OkStatus();
      }
      writing_ = true;
      current_ = std::move(b);
    }
    links_->Queued(bytes);
    HandoffRelease(this);
    GrpcStartScope grpc_start;
    StartWrite(&current_);
    return absl::OkStatus();
  }

  absl::Status Close() {
    bool start_done = false;
    {
      absl::MutexLock lock(&mu_);
      if (closing_) return absl::InternalError("stream closed twice");
      closing_ = true;
      // A broken stream gets no WritesDone; a write in flight starts it
      // from its own callback.
      if (!writing_ && !writes_done_ && !failed_) start_done = writes_done_ = true;
    }
    HandoffRelease(this);
    if (start_done) {
      GrpcStartScope grpc_start;
      StartWritesDone();
    }
    RemoveHold();  // nothing starts from outside from here on (it may run OnDone here)
    absl::MutexLock lock(&mu_);
    // A peer that is gone may never answer: give it a bound, then cancel.
    if (!mu_.AwaitWithTimeout(absl::Condition(&done_), absl::Seconds(5))) {
      mu_.Unlock();
      ctx_.TryCancel();
      mu_.Lock();
      mu_.Await(absl::Condition(&done_));
    }
    if (!status_.ok())
      return absl::Status(ToAbsl(status_).code(),
                          absl::StrCat("stream from slot ", links_->self_, " to slot ", to_, ": ",
                                       status_.error_message()));
    if (failed_) return Broken();
    return absl::OkStatus();
  }

  void OnWriteDone(bool ok) override {
    HandoffAcquire(this);
    CpuMeter::CallbackScope cpu(links_->cpu_);  // the next write is serialized here
    links_->Dequeued(current_.records().size());
    bool write_next = false, start_done = false;
    {
      absl::MutexLock lock(&mu_);
      if (!ok) {
        failed_ = true;  // OnDone follows with the status
        for (const wire::RayBatch& b : queue_) links_->Dequeued(b.records().size());
        queue_.clear();
        writing_ = false;
        return;
      }
      if (!queue_.empty()) {
        current_ = std::move(queue_.front());
        queue_.pop_front();
        write_next = true;
      } else {
        writing_ = false;
        if (closing_ && !writes_done_) start_done = writes_done_ = true;
      }
    }
    HandoffRelease(this);
    GrpcStartScope grpc_start;
    if (write_next) StartWrite(&current_);
    if (start_done) StartWritesDone();
  }

  void OnDone(const grpc::Status& s) override {
    HandoffAcquire(this);
    absl::MutexLock lock(&mu_);
    status_ = s;
    done_ = true;
  }

 private:
  absl::Status Broken() const {
    return absl::UnavailableError(
        absl::StrCat("stream from slot ", links_->self_, " to slot ", to_, " broke"));
  }
  PeerLinks* links_;
  const Slot to_;
  grpc::ClientContext ctx_;
  wire::ExchangeSummary summary_;
  absl::Mutex mu_;
  std::deque<wire::RayBatch> queue_ ABSL_GUARDED_BY(mu_);
  wire::RayBatch current_;  // the batch being written; the reactor's alone meanwhile
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool closing_ ABSL_GUARDED_BY(mu_) = false;
  bool writes_done_ ABSL_GUARDED_BY(mu_) = false;
  bool failed_ ABSL_GUARDED_BY(mu_) = false;
  bool done_ ABSL_GUARDED_BY(mu_) = false;
  grpc::Status status_ ABSL_GUARDED_BY(mu_);
};

PeerLinks::PeerLinks(Slot self, Slot n, std::function<wire::NodeService::Stub*(Slot)> stub)
    : self_(self), n_(n), stub_(std::move(stub)), streams_(n + 1) {}

PeerLinks::~PeerLinks() { (void)Close(); }

void PeerLinks::Queued(uint64_t bytes) {
  const uint64_t now = queued_bytes_.fetch_add(bytes, std::memory_order_relaxed) + bytes;
  uint64_t peak = peak_queued_bytes_.load(std::memory_order_relaxed);
  while (now > peak &&
         !peak_queued_bytes_.compare_exchange_weak(peak, now, std::memory_order_relaxed)) {
  }
}

void PeerLinks::Dequeued(uint64_t bytes) {
  queued_bytes_.fetch_sub(bytes, std::memory_order_relaxed);
}

absl::Status PeerLinks::Send(wire::RayBatch batch) {
  const Slot to = batch.to_slot();
  if (to < 1 || to > n_ || to == self_)
    return absl::InternalError(absl::StrCat("slot ", self_, ": no peer slot ", to));
  Stream* s = nullptr;
  {
    absl::MutexLock lock(&mu_);
    if (closed_) return absl::CancelledError(absl::StrCat("slot ", self_, ": links closed"));
    if (!streams_[to]) {
      wire::NodeService::Stub* stub = stub_(to);
      if (stub == nullptr)
        return absl::UnavailableError(absl::StrCat("slot ", self_, ": no channel to slot ", to));
      streams_[to] = std::make_unique<Stream>(this, to, stub);
    }
    s = streams_[to].get();
  }
  return s->Send(std::move(batch));
}

absl::Status PeerLinks::Close() {
  std::vector<std::unique_ptr<Stream>> streams;
  {
    absl::MutexLock lock(&mu_);
    closed_ = true;
    streams.swap(streams_);
  }
  absl::Status st;
  for (auto& s : streams)
    if (s) st.Update(s->Close());
  return st;
}

LinkBuffers::LinkBuffers(Slot self, Slot n, RecursionMode mode, PeerLinks& links,
                         std::vector<LinkTraffic>* traffic)
    : self_(self), mode_(mode), links_(links), traffic_(traffic), writers_(n + 1) {}

BatchWriter& LinkBuffers::WriterFor(Slot to) {
  std::unique_ptr<BatchWriter>& w = writers_[to];
  if (!w) w = std::make_unique<BatchWriter>(self_, to, mode_);
  if (w->packets() == 0) pending_.push_back(to);
  return *w;
}

void LinkBuffers::Add(Slot to, const RayPacket& p) {
  LinkTraffic& t = (*traffic_)[to];
  ++t.ray_packets;
  t.ray_bytes += WriterFor(to).Add(p);
  SendIfFull(to);
}

void LinkBuffers::Add(Slot to, const ReturnPacket& p) {
  LinkTraffic& t = (*traffic_)[to];
  ++t.return_packets;
  t.return_bytes += WriterFor(to).Add(p);
  SendIfFull(to);
}

void LinkBuffers::SendIfFull(Slot to) {
  if (writers_[to]->packets() < kBatchPackets) return;
  error_.Update(links_.Send(writers_[to]->Take()));
  pending_.erase(std::find(pending_.begin(), pending_.end(), to));
}

absl::Status LinkBuffers::FlushAll() {
  for (Slot to : pending_) error_.Update(links_.Send(writers_[to]->Take()));
  pending_.clear();
  return error_;
}

}  // namespace treeray
