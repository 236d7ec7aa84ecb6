#include "node/frame_tracer.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <variant>

#include "absl/strings/str_cat.h"
#include "common/cpu_time.h"

namespace treeray {
namespace {

constexpr uint64_t kPixelsPerIssue = 64;
// Spread over many slots, runs shrink so that each slot gets at least
// kRunsPerSlot of them (its share of the image's work then varies less),
// but to no fewer pixels than this.
constexpr uint64_t kMinPixelsPerIssue = 16;
constexpr uint64_t kRunsPerSlot = 64;

uint64_t RunPixels(const FrameTracer::Setup& s) {
  if (!s.spread_primaries) return kPixelsPerIssue;
  const uint64_t pixels = s.settings.end_pixel() - s.settings.first_pixel();
  return std::clamp<uint64_t>(pixels / (uint64_t{s.slot_count} * kRunsPerSlot), kMinPixelsPerIssue,
                              kPixelsPerIssue);
}
std::vector<uint64_t> OwnRuns(const FrameTracer::Setup& s, uint64_t run_pixels) {
  const uint64_t pixels = s.settings.end_pixel() - s.settings.first_pixel();
  return DealtRuns(s.issue_shares, s.slot, (pixels + run_pixels - 1) / run_pixels);
}

constexpr size_t kPopBatch = 64;
// The camera's node issues no primaries while this much is queued on its
// outgoing streams.
constexpr uint64_t kMaxQueuedBytes = 64ull << 20;
// Partly filled batches go out when a worker runs out of work; the
// camera's node first issues up to this many runs of primaries, so that
// its batches to the many peers of a big tree are not sent a few packets
// at a time.
constexpr int kIssuesPerFlush = 16;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

using Message = std::variant<RayPacket, ReturnPacket>;

}  // namespace

// This node's queue of packets, filled by its peers' streams. It holds at
// most about kInboxPackets: a stream whose batch finds it fuller pauses
// (its reactor reads no more, so HTTP/2 flow control stops the sender)
// until the workers have drained it below half. Workers wait on it, never
// on a timer: a packet, a wake-up (the coordinator's poll, which may let
// the camera issue again) or the frame's end rouses them.
class Inbox final : public PacketSink {
 public:
  static constexpr size_t kInboxPackets = 1 << 15;
  explicit Inbox(std::function<void(size_t, const absl::Status&)> reject)
      : reject_(std::move(reject)) {}

  void Deliver(DecodedBatch b) override {
    absl::MutexLock lock(&mu_);
    if (closed_) return;
    const size_t n = b.rays.size() + b.returns.size();
    if (n == 0) return;
    // Kept as the batch it came in: a queue of packets would allocate a
    // block every few packets here and free it in the worker that pops them.
    batches_.push_back({std::move(b), 0});
    queued_ += n;
    peak_ = std::max<uint64_t>(peak_, queued_);
  }
  void Reject(size_t packets, const absl::Status& why) override { reject_(packets, why); }
  bool RoomOrWait(std::function<void()> resume) override {
    {
      absl::MutexLock lock(&mu_);
      if (closed_ || queued_ < kInboxPackets) return true;
      paused_.push_back(std::move(resume));
    }
    return false;
  }

  // Takes up to kPopBatch packets; with `wait`, first sleeps until there
  // is one, a Wake() or Close().
  bool Pop(std::vector<Message>& out, bool wait) {
    std::vector<std::function<void()>> resume;
    {
      absl::MutexLock lock(&mu_);
      if (wait) {
        mu_.Await(absl::Condition(this, &Inbox::Ready));
        woken_ = false;
      }
      // In the order delivered: each batch's rays, then its returns.
      while (out.size() < kPopBatch && !batches_.empty()) {
        Queued& q = batches_.front();
        const size_t rays = q.b.rays.size(), all = rays + q.b.returns.size();
        for (; q.next < all && out.size() < kPopBatch; ++q.next, --queued_) {
          // Built in place: through a temporary variant, GCC's TSan build
          // warns that its copy may be uninitialized.
          if (q.next < rays)
            out.emplace_back(std::in_place_index<0>, std::move(q.b.rays[q.next]));
          else
            out.emplace_back(std::in_place_index<1>, q.b.returns[q.next - rays]);
        }
        if (q.next == all) batches_.pop_front();
      }
      if (!paused_.empty() && queued_ < kInboxPackets / 2) resume.swap(paused_);
    }
    for (auto& r : resume) r();
    return !out.empty();
  }
  void Wake() {
    absl::MutexLock lock(&mu_);
    woken_ = true;
  }
  // Frame over: every waiter leaves, paused streams read on (and their
  // packets are dropped).
  void Close() {
    std::vector<std::function<void()>> resume;
    {
      absl::MutexLock lock(&mu_);
      closed_ = true;
      resume.swap(paused_);
    }
    for (auto& r : resume) r();
  }
  uint64_t peak() {
    absl::MutexLock lock(&mu_);
    return peak_;
  }

 private:
  bool Ready() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return queued_ > 0 || woken_ || closed_; }
  std::function<void(size_t, const absl::Status&)> reject_;
  absl::Mutex mu_;
  // A delivered batch and how many of its packets were taken.
  struct Queued {
    DecodedBatch b;
    size_t next = 0;
  };
  std::deque<Queued> batches_ ABSL_GUARDED_BY(mu_);
  size_t queued_ ABSL_GUARDED_BY(mu_) = 0;  // packets not yet taken
  std::vector<std::function<void()>> paused_ ABSL_GUARDED_BY(mu_);
  bool woken_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t peak_ ABSL_GUARDED_BY(mu_) = 0;
};

namespace {

// One worker's view of the transport: packets for peers go out over its
// own streams, batched per destination; pixel sums into the frame's film.
class WorkerOutbox : public Outbox {
 public:
  WorkerOutbox(LinkBuffers& links, Film& film, std::atomic<uint64_t>& sent,
               std::function<void()> first_pixel, std::function<void(absl::Status)> fail)
      : links_(links),
        film_(film),
        sent_(sent),
        first_pixel_(std::move(first_pixel)),
        fail_(std::move(fail)) {
    pending_.reserve(kBatch);
  }
  ~WorkerOutbox() override { FlushPixels(); }
  void SendRay(Slot, Slot to, RayPacket p) override {
    sent_.fetch_add(1, std::memory_order_relaxed);
    links_.Add(to, p);
  }
  void SendReturn(Slot, Slot to, ReturnPacket p) override {
    sent_.fetch_add(1, std::memory_order_relaxed);
    links_.Add(to, p);
  }
  void AddToPixel(PixelContribution c) override {
    if (!seen_first_) {
      seen_first_ = true;
      first_pixel_();
    }
    pending_.push_back(c);
    if (pending_.size() >= kBatch) FlushPixels();
  }
  void Fail(absl::Status status) override { fail_(std::move(status)); }
  void FlushPixels() {
    if (pending_.empty()) return;
    if (absl::Status st = film_.AddAll(pending_); !st.ok()) fail_(std::move(st));
    pending_.clear();
  }

 private:
  static constexpr size_t kBatch = 4096;
  LinkBuffers& links_;
  Film& film_;
  std::atomic<uint64_t>& sent_;
  std::function<void()> first_pixel_;
  std::function<void(absl::Status)> fail_;
  bool seen_first_ = false;
  std::vector<PixelContribution> pending_;
};

}  // namespace

std::vector<uint64_t> DealtRuns(const std::vector<double>& shares, Slot slot, uint64_t runs) {
  // Run g goes to the slot whose share holds u(g) = frac(g * φ): the
  // golden-ratio sequence spreads every slot's runs over the image as
  // evenly as its share allows, and every slot computes the same owner.
  std::vector<double> cum(shares.size());
  double sum = 0;
  for (size_t k = 0; k < cum.size(); ++k) cum[k] = sum += shares[k];
  std::vector<uint64_t> own;
  if (cum.empty()) return own;
  constexpr double kPhi = 0.6180339887498949;
  for (uint64_t g = 0; g < runs; ++g) {
    const double u = std::fmod(static_cast<double>(g) * kPhi, 1.0) * sum;
    const size_t k =
        std::min<size_t>(std::upper_bound(cum.begin(), cum.end(), u) - cum.begin(), cum.size() - 1);
    if (k + 1 == slot) own.push_back(g);
  }
  return own;
}

FrameTracer::FrameTracer(Setup setup)
    : setup_cpu_start_(ThreadCpuSeconds()),
      setup_(std::move(setup)),
      pixels_total_(static_cast<uint64_t>(setup_.settings.image.width) *
                    setup_.settings.image.height),
      pixel_end_(setup_.settings.end_pixel()),
      run_pixels_(RunPixels(setup_)),
      own_runs_(setup_.spread_primaries && !setup_.issue_shares.empty()
                    ? OwnRuns(setup_, run_pixels_)
                    : std::vector<uint64_t>{}),
      cpu_start_(ProcessCpuSeconds()),
      routing_(setup_.c_boxes),
      camera_(setup_.settings.camera, setup_.settings.image),
      links_(setup_.slot, setup_.slot_count, setup_.peers),
      rays_by_worker_(setup_.workers) {
  const ShadingContext shading{setup_.materials, setup_.lights, setup_.settings.render,
                               setup_.textures.get()};
  node_ = std::make_unique<RayProtocol>(setup_.slot, setup_.geometry, &routing_, shading,
                                        setup_.settings.mode, setup_.copies);
  film_ = std::make_unique<Film>(static_cast<uint32_t>(pixels_total_));
  WireLimits limits{setup_.slot_count, static_cast<uint32_t>(pixels_total_), setup_.element_count,
                    setup_.settings.render.max_depth};
  limits.camera = &camera_;  // the frame outlives its receiver
  limits.width = setup_.settings.image.width;
  limits.seed = setup_.settings.render.seed;
  limits.spp = setup_.settings.render.spp;
  limits.lights = setup_.lights;
  limits.mode = setup_.settings.mode;
  inbox_ = std::make_unique<Inbox>([this](size_t packets, const absl::Status& why) {
    handled_.fetch_add(packets);  // dropped, but no longer in flight
    Fail(absl::InternalError(absl::StrCat("packets rejected: ", why.message())));
  });
  receiver_ = std::make_unique<ExchangeReceiver>(setup_.slot, limits, inbox_.get());
  absl::MutexLock lock(&mu_);
  workers_left_ = setup_.workers;
  counters_.slot_cpu_seconds = ThreadCpuSeconds() - setup_cpu_start_;  // the film, the streams
}

FrameTracer::~FrameTracer() { Close(); }

uint64_t FrameTracer::RunStart(uint64_t run) const {
  if (setup_.spread_primaries && !setup_.issue_shares.empty())
    return run < own_runs_.size() ? setup_.settings.first_pixel() + own_runs_[run] * run_pixels_
                                  : pixel_end_;
  // Spread: the frame's runs go in rounds of N, one to each slot, so every
  // slot's pixels are spread over the whole image. Within round j slot k
  // takes run j * N + (k - 1 + h(j)) mod N, h a hash: a fixed offset
  // would give a slot the same column of every row whenever N is a
  // multiple of the runs per row (N = 15 over 320 pixels: one slot's runs
  // all background, another's all on the scene).
  if (!setup_.spread_primaries) return setup_.settings.first_pixel() + run * run_pixels_;
  const uint64_t n = setup_.slot_count;
  uint64_t h = run + 0x9e3779b97f4a7c15ull;  // splitmix64's finaliser
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ull;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebull;
  h ^= h >> 31;
  const uint64_t global = run * n + (setup_.slot - 1 + h % n) % n;
  return setup_.settings.first_pixel() + global * run_pixels_;
}

bool FrameTracer::IssuingDone() const {
  return !Issues() || (RunStart(next_run_.load()) >= pixel_end_ && issuing_.load() == 0);
}

void FrameTracer::Fail(const absl::Status& st) {
  absl::MutexLock lock(&mu_);
  error_.Update(st);
}

absl::Status FrameTracer::error() {
  absl::MutexLock lock(&mu_);
  return error_;
}

grpc::ServerReadReactor<wire::RayBatch>* FrameTracer::NewReader(wire::ExchangeSummary* summary,
                                                                std::shared_ptr<const void> self) {
  return receiver_->NewReader(summary, std::move(self));
}

bool FrameTracer::IssuePrimaries(Outbox& out, SlotCounters& c) {
  // The issuing slots (the camera's, or every slot) issue the next
  // primaries while the cluster has room and their own streams are not
  // backed up (a slow peer slows them). With every slot issuing, each
  // counts the others as issuing as much as it did since the last count:
  // the cluster's count stays under the limit.
  const int64_t issuers = setup_.spread_primaries ? setup_.slot_count : 1;
  const int64_t in_flight =
      setup_.slot_count == 1
          ? static_cast<int64_t>(sent_.load() - handled_.load())
          : cluster_in_flight_.load() + issuers * (issued_.load() - issued_counted_.load());
  if (!Issues() || (setup_.spread_primaries && !may_issue_.load()) ||
      in_flight >= FrameTracer::kMaxInFlight || links_.queued_bytes() >= kMaxQueuedBytes ||
      RunStart(next_run_.load()) >= pixel_end_)
    return false;
  issuing_.fetch_add(1);
  const RenderSettings& rs = setup_.settings.render;
  const int w = setup_.settings.image.width;
  const auto busy_from = Clock::now();
  const uint64_t first = RunStart(next_run_.fetch_add(1));
  if (first >= pixel_end_) {
    issuing_.fetch_sub(1);
    return false;
  }
  const uint64_t last = std::min<uint64_t>(pixel_end_, first + run_pixels_);
  pixels_issued_.fetch_add(last - first);
  const uint64_t sent_before = sent_.load();
  if (node_->TracesRuns()) {
    thread_local std::vector<RayWork> run;
    run.clear();
    for (uint64_t pixel = first; pixel < last; ++pixel)
      for (int s = setup_.settings.first_sample(); s < setup_.settings.end_sample(); ++s)
        run.push_back(MakePrimaryRay(camera_, w, rs.seed, rs.spp, static_cast<uint32_t>(pixel),
                                     static_cast<uint32_t>(s)));
    node_->TraceRun(run, out, c);
  } else {
    thread_local std::vector<RayPacket> run;
    run.clear();
    for (uint64_t pixel = first; pixel < last; ++pixel) {
      for (int s = setup_.settings.first_sample(); s < setup_.settings.end_sample(); ++s) {
        RayPacket& p = run.emplace_back();
        p.ray = MakePrimaryRay(camera_, w, rs.seed, rs.spp, static_cast<uint32_t>(pixel),
                               static_cast<uint32_t>(s));
      }
    }
    node_->StartRays(run, /*coherent=*/true, out, c);
  }
  issued_.fetch_add(static_cast<int64_t>(sent_.load() - sent_before));
  c.busy_seconds += Seconds(busy_from);
  issuing_.fetch_sub(1);
  return true;
}

void FrameTracer::Work(int worker, std::atomic<uint64_t>& handled_total) {
  const double cpu_from = ThreadCpuSeconds();
  std::vector<LinkTraffic> traffic(setup_.slot_count + 1);
  SlotCounters c;
  {
    LinkBuffers links(setup_.slot, setup_.slot_count, setup_.settings.mode, links_, &traffic);
    WorkerOutbox out(
        links, *film_, sent_,
        [this] {
          if (!first_pixel_seen_.exchange(true)) first_pixel_seconds_.store(Seconds(start_));
        },
        [this](absl::Status st) { Fail(st); });
    std::vector<Message> batch;
    batch.reserve(kPopBatch);
    int issues_since_flush = 0;
    while (!closing_.load(std::memory_order_acquire)) {
      if (!batch.empty() || inbox_->Pop(batch, /*wait=*/false)) {
        const auto busy_from = Clock::now();
        for (Message& m : batch) {
          if (auto* ray = std::get_if<RayPacket>(&m)) {
            node_->HandleRay(std::move(*ray), out, c);
          } else {
            node_->HandleReturn(std::get<ReturnPacket>(m), out, c);
          }
        }
        c.busy_seconds += Seconds(busy_from);
        // Counted handled only once what it spawned is counted sent.
        handled_.fetch_add(batch.size(), std::memory_order_acq_rel);
        handled_total.fetch_add(batch.size(), std::memory_order_relaxed);
        batch.clear();
        rays_by_worker_[worker].store(c.trace.TotalRays(), std::memory_order_relaxed);
        continue;
      }
      if (issues_since_flush < kIssuesPerFlush && IssuePrimaries(out, c)) {
        ++issues_since_flush;
        rays_by_worker_[worker].store(c.trace.TotalRays(), std::memory_order_relaxed);
        continue;
      }
      // Nothing to do: what this worker batched must go out first.
      issues_since_flush = 0;
      if (absl::Status st = links.FlushAll(); !st.ok()) {
        Fail(st);
        break;
      }
      out.FlushPixels();
      if (IssuePrimaries(out, c)) {
        rays_by_worker_[worker].store(c.trace.TotalRays(), std::memory_order_relaxed);
        continue;
      }
      inbox_->Pop(batch, /*wait=*/true);  // sleeps until a packet, a poll or the end
    }
    out.FlushPixels();
    if (absl::Status st = links.FlushAll(); !st.ok() && !closing_.load()) Fail(st);
  }
  c.slot_cpu_seconds = ThreadCpuSeconds() - cpu_from;
  absl::MutexLock lock(&mu_);
  counters_.Add(c);
  if (traffic_.size() < traffic.size()) traffic_.resize(traffic.size());
  for (size_t i = 0; i < traffic.size(); ++i) traffic_[i].Add(traffic[i]);
  --workers_left_;
}

void FrameTracer::Close() {
  closing_.store(true, std::memory_order_release);
  inbox_->Close();
  {
    absl::MutexLock lock(&mu_);
    mu_.Await(absl::Condition(
        +[](int* left) { return *left == 0; }, &workers_left_));
    if (closed_) return;
    closed_ = true;
    counters_.peak_inbox = inbox_->peak();
    counters_.cpu_seconds = ProcessCpuSeconds() - cpu_start_;
  }
  // Every packet was handled before the frame was collected; what a stream
  // says as it ends no longer matters to the image.
  (void)links_.Close();
  absl::MutexLock lock(&mu_);
  counters_.peak_queued_bytes = links_.peak_queued_bytes();
  // The workers' CPU is in already; the streams' callbacks ran on gRPC's
  // threads, on this slot's behalf.
  counters_.slot_cpu_seconds += receiver_->cpu_seconds() + links_.cpu_seconds();
}

FrameTracer::State FrameTracer::Poll(int64_t cluster_in_flight) {
  // The count the coordinator sends was summed from the previous poll's
  // answers, which held what this slot had issued by then (issued_mark_,
  // read before those answers' counts): only what it issued since is
  // missing from it. (Resetting at each poll would lose what was issued
  // between that count and this poll, once per issuing slot.)
  cluster_in_flight_.store(cluster_in_flight);
  issued_counted_.store(issued_mark_.load());
  issued_mark_.store(issued_.load());
  may_issue_.store(true);        // every slot has started
  if (Issues()) inbox_->Wake();  // the cluster may have room for primaries again
  State s;
  // Handled before sent: a packet handled after this read was sent before
  // the next one, so a stable equal count means nothing is in flight.
  s.handled = handled_.load(std::memory_order_acquire);
  s.sent = sent_.load(std::memory_order_acquire);
  s.issuing_done = IssuingDone();
  s.pixels_issued = pixels_issued_.load();
  for (const auto& r : rays_by_worker_) s.rays_traced += r.load(std::memory_order_relaxed);
  s.error = error();
  return s;
}

SlotCounters FrameTracer::counters() {
  absl::MutexLock lock(&mu_);
  return counters_;
}

std::vector<LinkTraffic> FrameTracer::traffic() {
  absl::MutexLock lock(&mu_);
  return traffic_;
}

}  // namespace treeray
