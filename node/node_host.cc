#include "node/node_host.h"

#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdio>
#include <deque>
#include <variant>

#include <sys/resource.h>

#include "absl/strings/str_cat.h"
#include "common/camera.h"
#include "common/interval_rules.h"
#include "common/sampling.h"
#include "common/thread_pool.h"
#include "node/film.h"
#include "node/grpc_status.h"
#include "node/peer_links.h"
#include "node/scene_wire.h"
#include "node/slot_node.h"

namespace treeray {
namespace {

using Clock = std::chrono::steady_clock;
constexpr int kPixelsPerIssue = 64;
// Primaries are issued only while fewer packets than this are in flight in
// the whole cluster (as last counted), so queues stay bounded whatever the
// image size: every other packet descends from a primary.
constexpr int64_t kMaxInFlight = 1 << 16;
constexpr size_t kPopBatch = 64;
// The camera's node issues no primaries while this much is queued on its
// outgoing streams.
constexpr uint64_t kMaxQueuedBytes = 64ull << 20;
constexpr int kElementsPerMessage = 4096;

double Seconds(Clock::time_point since) { return std::chrono::duration<double>(Clock::now() - since).count(); }

double ProcessCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

grpc::Status Fail(grpc::StatusCode code, const std::string& what) { return grpc::Status(code, what); }

using Message = std::variant<RayPacket, ReturnPacket>;

// This node's queue of packets, filled by its peers' streams. It holds at
// most about kInboxPackets: a stream whose batch finds it fuller pauses
// (its reactor reads no more, so HTTP/2 flow control stops the sender)
// until the workers have drained it below half. Workers wait on it, never
// on a timer: a packet, a wake-up (the coordinator's poll, which may let
// the camera issue again) or the frame's end rouses them.
class Inbox final : public PacketSink {
 public:
  static constexpr size_t kInboxPackets = 1 << 15;
  explicit Inbox(std::function<void(size_t, const absl::Status&)> reject) : reject_(std::move(reject)) {}

  void Deliver(DecodedBatch b) override {
    absl::MutexLock lock(&mu_);
    if (closed_) return;
    for (RayPacket& r : b.rays) items_.push_back(std::move(r));
    for (ReturnPacket& r : b.returns) items_.push_back(r);
    peak_ = std::max<uint64_t>(peak_, items_.size());
  }
  void Reject(size_t packets, const absl::Status& why) override { reject_(packets, why); }
  bool RoomOrWait(std::function<void()> resume) override {
    {
      absl::MutexLock lock(&mu_);
      if (closed_ || items_.size() < kInboxPackets) return true;
      paused_.push_back(std::move(resume));
    }
    return false;
  }

  // Takes up to kPopBatch packets; with `wait`, sleeps until there is one,
  // a Wake() or Close().
  bool Pop(std::vector<Message>& out, bool wait) {
    std::vector<std::function<void()>> resume;
    {
      absl::MutexLock lock(&mu_);
      if (wait) {
        mu_.Await(absl::Condition(this, &Inbox::Ready));
        woken_ = false;
      }
      const size_t n = std::min(kPopBatch, items_.size());
      for (size_t i = 0; i < n; ++i) {
        out.push_back(std::move(items_.front()));
        items_.pop_front();
      }
      if (!paused_.empty() && items_.size() < kInboxPackets / 2) resume.swap(paused_);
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
  bool Ready() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return !items_.empty() || woken_ || closed_; }
  std::function<void(size_t, const absl::Status&)> reject_;
  absl::Mutex mu_;
  std::deque<Message> items_ ABSL_GUARDED_BY(mu_);
  std::vector<std::function<void()>> paused_ ABSL_GUARDED_BY(mu_);
  bool woken_ ABSL_GUARDED_BY(mu_) = false;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t peak_ ABSL_GUARDED_BY(mu_) = 0;
};

// A stream that is refused before it starts (no frame here).
class RefusedStream final : public grpc::ServerReadReactor<wire::RayBatch> {
 public:
  explicit RefusedStream(grpc::Status why) { Finish(why); }
  void OnDone() override { delete this; }
};

}  // namespace

grpc::ChannelArguments ClusterChannelArgs() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  return args;
}

ChannelFactory TcpChannels() {
  return [](const std::string& address) {
    return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), ClusterChannelArgs());
  };
}

// Everything one frame needs at this node. Workers join it when it starts
// and leave when it is closed.
struct NodeHost::Frame {
  uint64_t id = 0;
  std::shared_ptr<const Config> config;
  FrameSettings settings;
  Slot camera_slot = 0;
  std::unique_ptr<RoutingTable> routing;
  std::unique_ptr<SlotNode> node;
  std::unique_ptr<Camera> camera;
  std::unique_ptr<PeerLinks> links;  // shared by the workers
  std::unique_ptr<Inbox> inbox;
  std::unique_ptr<ExchangeReceiver> receiver;
  std::unique_ptr<Film> film;
  Clock::time_point start = Clock::now();

  // Termination (coordinator's double count) and back-pressure.
  std::atomic<uint64_t> sent{0}, handled{0};
  std::atomic<uint64_t> next_pixel{0};
  uint64_t pixels_total = 0;
  std::atomic<int> issuing{0};
  std::atomic<int64_t> cluster_in_flight{0};
  std::atomic<int64_t> issued_since_poll{0};
  std::atomic<bool> closing{false};
  std::atomic<bool> first_pixel_seen{false};
  std::atomic<double> first_pixel_seconds{-1};
  double cpu_start = 0;  // the process's CPU seconds when the frame started

  absl::Mutex mu;
  absl::Status error ABSL_GUARDED_BY(mu);
  int workers_left ABSL_GUARDED_BY(mu) = 0;  // workers still in the frame
  SlotCounters counters ABSL_GUARDED_BY(mu);
  std::vector<LinkTraffic> traffic ABSL_GUARDED_BY(mu);
  std::vector<std::atomic<uint64_t>> rays_by_worker;

  explicit Frame(int threads) : rays_by_worker(threads) {}
  bool IsCamera() const { return camera_slot == config->slot; }
  bool IssuingDone() const { return !IsCamera() || (next_pixel.load() >= pixels_total && issuing.load() == 0); }
  void Fail(const absl::Status& st) {
    absl::MutexLock lock(&mu);
    error.Update(st);
  }
};

namespace {

// One worker's view of the transport: packets for peers go out over its
// own streams, batched per destination; pixel sums into the frame's film.
class WorkerOutbox : public Outbox {
 public:
  WorkerOutbox(LinkBuffers& links, Film& film, std::atomic<uint64_t>& sent, std::function<void()> first_pixel)
      : links_(links), film_(film), sent_(sent), first_pixel_(std::move(first_pixel)) {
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
  void FlushPixels() {
    if (pending_.empty()) return;
    film_.AddAll(pending_);
    pending_.clear();
  }

 private:
  static constexpr size_t kBatch = 4096;
  LinkBuffers& links_;
  Film& film_;
  std::atomic<uint64_t>& sent_;
  std::function<void()> first_pixel_;
  bool seen_first_ = false;
  std::vector<PixelContribution> pending_;
};

}  // namespace

NodeHost::NodeHost(NodeOptions options)
    : options_(std::move(options)), threads_(options_.threads > 0 ? options_.threads : DefaultThreadCount()) {
  device_ = options_.device;
  workers_.reserve(threads_);
  for (int w = 0; w < threads_; ++w) workers_.emplace_back([this, w] { WorkerLoop(w); });
}

NodeHost::~NodeHost() { Stop(); }

void NodeHost::Stop() {
  std::shared_ptr<Frame> f;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return;
    stopping_ = true;
    f = frame_;
  }
  if (f) CloseFrame(f);
  for (std::thread& t : workers_) t.join();
  workers_.clear();
}

void NodeHost::WorkerLoop(int worker) {
  // Every worker joins every frame ever started, even one closed before
  // it woke: CloseFrame counts on each of them leaving it.
  uint64_t seen = 0;
  for (;;) {
    std::shared_ptr<Frame> f;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this, &seen]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return stopping_ || frame_generation_ != seen;
      };
      mu_.Await(absl::Condition(&ready));
      if (frame_generation_ == seen) return;  // stopping, nothing new to leave
      seen = frame_generation_;
      f = latest_;
    }
    TraceFrame(*f, worker);
  }
}

wire::NodeService::Stub* NodeHost::Peer(Slot k) {
  absl::MutexLock lock(&mu_);
  if (k == 0 || k >= peers_.size()) return nullptr;
  if (!peers_[k]) peers_[k] = wire::NodeService::NewStub(options_.channels(config_->peers[k - 1]));
  return peers_[k].get();
}

void NodeHost::TraceFrame(Frame& f, int worker) {
  const Config& cfg = *f.config;
  std::vector<LinkTraffic> traffic(cfg.slot_count + 1);
  SlotCounters c;
  {
    LinkBuffers links(cfg.slot, cfg.slot_count, f.settings.mode, *f.links, &traffic);
    WorkerOutbox out(links, *f.film, f.sent, [&f] {
      if (!f.first_pixel_seen.exchange(true)) f.first_pixel_seconds.store(Seconds(f.start));
    });
    const RenderSettings& rs = f.settings.render;
    const int w = f.settings.image.width;
    std::vector<Message> batch;
    batch.reserve(kPopBatch);
    while (!f.closing.load(std::memory_order_acquire)) {
      if (!batch.empty() || f.inbox->Pop(batch, /*wait=*/false)) {
        const auto busy_from = Clock::now();
        for (Message& m : batch) {
          if (auto* ray = std::get_if<RayPacket>(&m)) {
            f.node->HandleRay(std::move(*ray), out, c);
          } else {
            f.node->HandleReturn(std::get<ReturnPacket>(m), out, c);
          }
        }
        c.busy_seconds += Seconds(busy_from);
        // Counted handled only once what it spawned is counted sent.
        f.handled.fetch_add(batch.size(), std::memory_order_acq_rel);
        rays_handled_.fetch_add(batch.size(), std::memory_order_relaxed);
        batch.clear();
        f.rays_by_worker[worker].store(c.trace.TotalRays(), std::memory_order_relaxed);
        continue;
      }
      // Nothing queued: what this worker batched must go out first.
      if (absl::Status st = links.FlushAll(); !st.ok()) {
        f.Fail(st);
        break;
      }
      out.FlushPixels();
      // The camera's node issues the next primaries while the cluster has
      // room and its own streams are not backed up (a slow peer slows it).
      const int64_t in_flight = cfg.slot_count == 1
                                    ? static_cast<int64_t>(f.sent.load() - f.handled.load())
                                    : f.cluster_in_flight.load() + f.issued_since_poll.load();
      if (f.IsCamera() && in_flight < kMaxInFlight && f.links->queued_bytes() < kMaxQueuedBytes &&
          f.next_pixel.load() < f.pixels_total) {
        f.issuing.fetch_add(1);
        const auto busy_from = Clock::now();
        const uint64_t first = f.next_pixel.fetch_add(kPixelsPerIssue);
        const uint64_t last = std::min<uint64_t>(f.pixels_total, first + kPixelsPerIssue);
        const uint64_t sent_before = f.sent.load();
        for (uint64_t pixel = first; pixel < last; ++pixel) {
          for (int s = 0; s < rs.spp; ++s) {
            RayPacket p;
            p.ray = MakePrimaryRay(*f.camera, w, rs.seed, rs.spp, static_cast<uint32_t>(pixel), static_cast<uint32_t>(s));
            f.node->StartRay(std::move(p), out, c);
          }
        }
        f.issued_since_poll.fetch_add(static_cast<int64_t>(f.sent.load() - sent_before));
        c.busy_seconds += Seconds(busy_from);
        f.issuing.fetch_sub(1);
        f.rays_by_worker[worker].store(c.trace.TotalRays(), std::memory_order_relaxed);
        continue;
      }
      f.inbox->Pop(batch, /*wait=*/true);  // sleeps until a packet, a poll or the end
    }
    out.FlushPixels();
    if (absl::Status st = links.FlushAll(); !st.ok() && !f.closing.load()) f.Fail(st);
  }
  absl::MutexLock lock(&f.mu);
  f.counters.Add(c);
  if (f.traffic.size() < traffic.size()) f.traffic.resize(traffic.size());
  for (size_t i = 0; i < traffic.size(); ++i) f.traffic[i].Add(traffic[i]);
  --f.workers_left;
}

void NodeHost::CloseFrame(const std::shared_ptr<Frame>& f) {
  f->closing.store(true, std::memory_order_release);
  f->inbox->Close();
  {
    absl::MutexLock lock(&f->mu);
    f->mu.Await(absl::Condition(
        +[](int* left) { return *left == 0; }, &f->workers_left));
  }
  // Every packet was handled before the frame was collected; what a stream
  // says as it ends no longer matters to the image.
  (void)f->links->Close();
}

std::shared_ptr<NodeHost::Frame> NodeHost::CurrentFrame(uint64_t id, grpc::Status* error) {
  absl::MutexLock lock(&mu_);
  if (!frame_ || frame_->id != id) {
    *error = Fail(grpc::StatusCode::FAILED_PRECONDITION,
                  absl::StrCat("slot ", config_ ? config_->slot : 0, ": no frame ", id, " here"));
    return nullptr;
  }
  return frame_;
}

grpc::Status NodeHost::Configure(grpc::ServerContext*, const wire::NodeConfig* in, wire::Empty*) {
  auto cfg = std::make_shared<Config>();
  if (in->slot_count() < 1 || in->slot() < 1 || in->slot() > in->slot_count())
    return Fail(grpc::StatusCode::INVALID_ARGUMENT, absl::StrCat("configure: slot ", in->slot(), " of ",
                                                                 in->slot_count(), " is not a slot of the tree"));
  if (in->slot_count() > 65535)
    return Fail(grpc::StatusCode::INVALID_ARGUMENT,
                absl::StrCat("configure: ", in->slot_count(), " slots; a route names slots in 16 bits"));
  if (static_cast<uint32_t>(in->peers_size()) != in->slot_count())
    return Fail(grpc::StatusCode::INVALID_ARGUMENT, "configure: one peer address per slot is needed");
  if (in->materials_size() < 1) return Fail(grpc::StatusCode::INVALID_ARGUMENT, "configure: no materials");
  cfg->slot = in->slot();
  cfg->slot_count = in->slot_count();
  cfg->capacity = in->capacity();
  cfg->peers.assign(in->peers().begin(), in->peers().end());
  for (int i = 0; i < in->materials_size(); ++i) {
    auto m = FromWire(in->materials(i), i);
    if (!m.ok()) return ToGrpc(m.status());
    cfg->materials.push_back(*m);
  }
  for (int i = 0; i < in->lights_size(); ++i) {
    auto l = FromWire(in->lights(i), i);
    if (!l.ok()) return ToGrpc(l.status());
    cfg->lights.push_back(*l);
  }
  cfg->element_count = in->element_count();
  cfg->scene_version = in->scene_version();
  if (!std::isfinite(in->ray_reach()) || in->ray_reach() < 0)
    return Fail(grpc::StatusCode::INVALID_ARGUMENT, absl::StrCat("configure: ray_reach ", in->ray_reach(),
                                                                 " is not finite and >= 0"));
  cfg->ray_reach = in->ray_reach();
  std::shared_ptr<Frame> old;
  {
    absl::MutexLock lock(&mu_);
    old = std::move(frame_);
  }
  if (old) CloseFrame(old);
  absl::MutexLock lock(&mu_);
  config_ = cfg;
  state_ = std::make_unique<SlotState>(cfg->slot, cfg->slot_count);
  processor_.reset();
  peers_.clear();
  peers_.resize(cfg->slot_count + 1);
  if (options_.log)
    std::fprintf(stderr, "treeray-node: slot %u of %u configured (scene version %llu)\n", cfg->slot,
                 cfg->slot_count, static_cast<unsigned long long>(cfg->scene_version));
  return grpc::Status::OK;
}

grpc::Status NodeHost::Place(grpc::ServerContext*, grpc::ServerReader<wire::ElementBatch>* reader,
                             wire::PlaceReply* reply) {
  std::shared_ptr<const Config> cfg;
  {
    absl::MutexLock lock(&mu_);
    cfg = config_;
  }
  if (!cfg) return Fail(grpc::StatusCode::FAILED_PRECONDITION, "place: node not configured");
  const std::string where = absl::StrCat("slot ", cfg->slot, ": place: ");
  // Elements by scene id; ids must be unique.
  std::vector<std::pair<ElementId, Element>> given;
  std::vector<TreeElement> batch;
  wire::ElementBatch msg;
  while (reader->Read(&msg)) {
    for (const wire::Element& m : msg.elements()) {
      auto e = FromWire(m, cfg->element_count, cfg->materials.size());
      if (!e.ok()) return Fail(grpc::StatusCode::INVALID_ARGUMENT, where + std::string(e.status().message()));
      batch.push_back({m.id(), PaddedBox(e->Bounds())});
      given.emplace_back(m.id(), *e);
    }
  }
  std::sort(given.begin(), given.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  for (size_t i = 1; i < given.size(); ++i)
    if (given[i].first == given[i - 1].first)
      return Fail(grpc::StatusCode::INVALID_ARGUMENT, absl::StrCat(where, "element ", given[i].first, " given twice"));
  auto find = [&given](ElementId id) -> const Element& {
    return std::lower_bound(given.begin(), given.end(), id,
                            [](const auto& a, ElementId v) { return a.first < v; })
        ->second;
  };

  auto state = std::make_unique<SlotState>(cfg->slot, cfg->slot_count);
  BatchSplit split = BalanceBatchStep(*state, std::move(batch), cfg->capacity, cfg->slot_count);

  // The children's shares go down while this slot builds its intersector.
  struct ChildCall {
    Slot slot = 0;
    grpc::Status status;
    wire::PlaceReply reply;
  };
  ChildCall calls[2];
  std::vector<std::thread> senders;
  for (int side = 0; side < 2; ++side) {
    if (!state->HasChild(side)) continue;
    const Slot child = side == kLeftSide ? LeftSlot(cfg->slot) : RightSlot(cfg->slot);
    calls[side].slot = child;
    senders.emplace_back([this, &calls, &split, &find, side, child] {
      wire::NodeService::Stub* stub = Peer(child);
      if (stub == nullptr) {
        calls[side].status = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no channel");
        return;
      }
      grpc::ClientContext ctx;
      auto writer = stub->Place(&ctx, &calls[side].reply);
      wire::ElementBatch out;
      bool ok = true;
      for (const TreeElement& te : split.to_child[side]) {
        ToWire(te.id, find(te.id), *out.add_elements());
        if (out.elements_size() >= kElementsPerMessage) {
          ok = ok && writer->Write(out);
          out.clear_elements();
        }
      }
      if (out.elements_size() > 0) ok = ok && writer->Write(out);
      writer->WritesDone();
      calls[side].status = writer->Finish();
    });
  }
  std::vector<ElementId> ids;
  ids.reserve(state->size());
  for (const auto& [id, box] : state->elements()) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  std::vector<Element> mine;
  mine.reserve(ids.size());
  for (ElementId id : ids) mine.push_back(find(id));
  absl::Status built;
  std::shared_ptr<const Processor> processor;
  if (!device_) {
    auto dev = EmbreeDevice::Create();
    if (dev.ok()) device_ = *dev;
    built = dev.status();
  }
  if (built.ok()) {
    auto proc = Processor::Create(device_, std::move(mine), std::move(ids),
                                  ShadingContext{&cfg->materials, &cfg->lights, RenderSettings{}}, cfg->ray_reach);
    if (proc.ok()) processor = *std::move(proc);
    built = proc.status();
  }
  for (std::thread& t : senders) t.join();
  if (!built.ok()) return Fail(grpc::StatusCode::INTERNAL, where + std::string(built.message()));
  for (const ChildCall& call : calls) {
    if (call.slot == 0) continue;
    if (!call.status.ok())
      return Fail(call.status.error_code(), absl::StrCat(where, "slot ", call.slot, " at ", cfg->peers[call.slot - 1],
                                                         ": ", call.status.error_message()));
    for (const wire::SlotSummary& s : call.reply.slots()) *reply->add_slots() = s;
  }
  wire::SlotSummary& own = *reply->add_slots();
  own.set_slot(cfg->slot);
  ToWire(state->size() > 0 ? state->CBox() : Box(), *own.mutable_c_box());
  ToWire(state->SubtreeBox(), *own.mutable_subtree_box());
  own.set_elements(state->size());
  absl::MutexLock lock(&mu_);
  if (config_ != cfg) return Fail(grpc::StatusCode::ABORTED, where + "reconfigured while placing");
  state_ = std::move(state);
  processor_ = std::move(processor);
  return grpc::Status::OK;
}

grpc::Status NodeHost::StartFrame(grpc::ServerContext*, const wire::FrameSetup* setup, wire::Empty*) {
  std::shared_ptr<const Config> cfg;
  std::shared_ptr<const Processor> processor;
  std::shared_ptr<Frame> old;
  {
    absl::MutexLock lock(&mu_);
    cfg = config_;
    processor = processor_;
    old = std::move(frame_);
  }
  if (old) CloseFrame(old);
  if (!cfg || !processor) return Fail(grpc::StatusCode::FAILED_PRECONDITION, "start frame: node holds no scene");
  const std::string where = absl::StrCat("slot ", cfg->slot, ": start frame: ");
  auto settings = FromWire(setup->settings());
  if (!settings.ok()) return Fail(grpc::StatusCode::INVALID_ARGUMENT, where + std::string(settings.status().message()));
  if (static_cast<uint32_t>(setup->c_boxes_size()) != cfg->slot_count)
    return Fail(grpc::StatusCode::INVALID_ARGUMENT, where + "one routing box per slot is needed");
  if (setup->camera_slot() < 1 || setup->camera_slot() > cfg->slot_count)
    return Fail(grpc::StatusCode::INVALID_ARGUMENT, where + "camera slot out of range");
  std::vector<Box> boxes(cfg->slot_count + 1);
  for (int i = 0; i < setup->c_boxes_size(); ++i) {
    auto b = FromWire(setup->c_boxes(i), "c_boxes");
    if (!b.ok()) return Fail(grpc::StatusCode::INVALID_ARGUMENT, where + std::string(b.status().message()));
    boxes[i + 1] = *b;
  }
  auto f = std::make_shared<Frame>(threads_);
  f->id = setup->frame();
  f->cpu_start = ProcessCpuSeconds();
  f->config = cfg;
  f->settings = *settings;
  f->camera_slot = setup->camera_slot();
  f->routing = std::make_unique<RoutingTable>(std::move(boxes));
  const ShadingContext shading{&cfg->materials, &cfg->lights, f->settings.render};
  f->node = std::make_unique<SlotNode>(cfg->slot, processor, f->routing.get(), shading, f->settings.mode);
  f->camera = std::make_unique<Camera>(f->settings.camera, f->settings.image);
  f->pixels_total = static_cast<uint64_t>(f->settings.image.width) * f->settings.image.height;
  f->film = std::make_unique<Film>(static_cast<uint32_t>(f->pixels_total));
  WireLimits limits{cfg->slot_count, static_cast<uint32_t>(f->pixels_total), cfg->element_count,
                    f->settings.render.max_depth};
  limits.camera = f->camera.get();  // the frame owns it and outlives its receiver
  limits.width = f->settings.image.width;
  limits.seed = f->settings.render.seed;
  limits.spp = f->settings.render.spp;
  limits.lights = &cfg->lights;  // the frame holds cfg
  limits.mode = f->settings.mode;
  Frame* raw = f.get();
  f->inbox = std::make_unique<Inbox>([raw](size_t packets, const absl::Status& why) {
    raw->handled.fetch_add(packets);  // dropped, but no longer in flight
    raw->Fail(absl::InternalError(absl::StrCat("packets rejected: ", why.message())));
  });
  f->receiver = std::make_unique<ExchangeReceiver>(cfg->slot, limits, f->inbox.get());
  f->links = std::make_unique<PeerLinks>(cfg->slot, cfg->slot_count, [this](Slot k) { return Peer(k); });
  {
    absl::MutexLock flock(&f->mu);
    f->workers_left = threads_;
  }
  absl::MutexLock lock(&mu_);
  if (stopping_) return Fail(grpc::StatusCode::UNAVAILABLE, where + "node is stopping");
  frame_ = f;
  latest_ = f;
  ++frame_generation_;
  if (options_.log)
    std::fprintf(stderr, "treeray-node: slot %u: frame %llu started\n", cfg->slot,
                 static_cast<unsigned long long>(f->id));
  return grpc::Status::OK;
}

grpc::Status NodeHost::Poll(grpc::ServerContext*, const wire::FrameQuery* query, wire::FrameState* state) {
  grpc::Status error;
  std::shared_ptr<Frame> f = CurrentFrame(query->frame(), &error);
  if (!f) return error;
  f->cluster_in_flight.store(query->cluster_in_flight());
  f->issued_since_poll.store(0);
  if (f->IsCamera()) f->inbox->Wake();  // the cluster may have room for primaries again
  state->set_frame(f->id);
  // Handled before sent: a packet handled after this read was sent before
  // the next one, so a stable equal count means nothing is in flight.
  state->set_handled(f->handled.load(std::memory_order_acquire));
  state->set_sent(f->sent.load(std::memory_order_acquire));
  state->set_issuing_done(f->IssuingDone());
  state->set_pixels_issued(std::min<uint64_t>(f->next_pixel.load(), f->pixels_total));
  uint64_t rays = 0;
  for (const auto& r : f->rays_by_worker) rays += r.load(std::memory_order_relaxed);
  state->set_rays_traced(rays);
  absl::MutexLock lock(&f->mu);
  if (!f->error.ok()) state->set_error(std::string(f->error.message()));
  return grpc::Status::OK;
}

grpc::Status NodeHost::CollectFrame(grpc::ServerContext*, const wire::FrameQuery* query,
                                    grpc::ServerWriter<wire::FrameOutput>* writer) {
  grpc::Status error;
  std::shared_ptr<Frame> f = CurrentFrame(query->frame(), &error);
  if (!f) return error;
  CloseFrame(f);
  {
    absl::MutexLock lock(&f->mu);
    if (!f->error.ok()) return ToGrpc(f->error);
  }
  bool ok = true;
  f->film->ForEachTile([&](uint32_t first, const ExactSum* sums, uint32_t count) {
    if (!ok) return;
    wire::FrameOutput out;
    wire::FilmTile& tile = *out.mutable_tile();
    tile.set_first_pixel(first);
    for (uint32_t i = 0; i < count; ++i)
      for (int ch = 0; ch < 3; ++ch) {
        const absl::int128 v = sums[i].raw(ch);
        tile.add_hi(absl::Int128High64(v));
        tile.add_lo(absl::Int128Low64(v));
      }
    ok = writer->Write(out);
  });
  wire::FrameOutput out;
  wire::NodeFrameStats& stats = *out.mutable_stats();
  stats.set_slot(f->config->slot);
  stats.set_first_pixel_seconds(f->first_pixel_seconds.load());
  absl::MutexLock lock(&f->mu);
  SlotCounters counters = f->counters;
  counters.peak_inbox = f->inbox->peak();
  counters.peak_queued_bytes = f->links->peak_queued_bytes();
  counters.cpu_seconds = ProcessCpuSeconds() - f->cpu_start;
  ToWire(counters, *stats.mutable_counters());
  for (size_t to = 0; to < f->traffic.size(); ++to)
    if (!f->traffic[to].Empty()) ToWire(f->config->slot, static_cast<Slot>(to), f->traffic[to], *stats.add_links());
  if (ok) writer->Write(out);
  return grpc::Status::OK;
}

grpc::Status NodeHost::AbortFrame(grpc::ServerContext*, const wire::FrameQuery* query, wire::Empty*) {
  std::shared_ptr<Frame> f;
  {
    absl::MutexLock lock(&mu_);
    if (!frame_ || frame_->id != query->frame()) return grpc::Status::OK;
    f = std::move(frame_);
  }
  CloseFrame(f);
  return grpc::Status::OK;
}

grpc::Status NodeHost::GetStatus(grpc::ServerContext*, const wire::Empty*, wire::NodeStatus* status) {
  absl::MutexLock lock(&mu_);
  if (config_) {
    status->set_slot(config_->slot);
    status->set_scene_version(config_->scene_version);
    status->set_capacity(config_->capacity);
  }
  status->set_elements(processor_ ? processor_->size() : 0);
  status->set_rays_handled(rays_handled_.load());
  return grpc::Status::OK;
}

grpc::ServerReadReactor<wire::RayBatch>* NodeHost::Exchange(grpc::CallbackServerContext*,
                                                           wire::ExchangeSummary* summary) {
  std::shared_ptr<Frame> f;
  {
    absl::MutexLock lock(&mu_);
    f = frame_;
  }
  if (!f) return new RefusedStream(Fail(grpc::StatusCode::FAILED_PRECONDITION, "exchange: no frame is running here"));
  // The stream holds the frame; closing the frame resumes a paused one.
  return f->receiver->NewReader(summary, f);
}

}  // namespace treeray
