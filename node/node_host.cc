#include "node/node_host.h"

#include <malloc.h>
#include <unistd.h>

#include <chrono>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "absl/cleanup/cleanup.h"
#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "common/interval_rules.h"
#include "common/process_memory.h"
#include "common/thread_pool.h"
#include "node/grpc_status.h"
#include "node/placement.h"
#include "node/scene_wire.h"
#include "node/tree_edit.h"
#include "common/log_line.h"

namespace treeray {
namespace {

constexpr int kElementsPerMessage = 4096;

grpc::Status Fail(grpc::StatusCode code, const std::string& what) { return grpc::Status(code, what); }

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

NodeHost::NodeHost(NodeOptions options)
    : options_(std::move(options)), threads_(options_.threads > 0 ? options_.threads : DefaultThreadCount()) {
  device_ = options_.device;
  workers_.reserve(threads_);
  for (int w = 0; w < threads_; ++w) workers_.emplace_back([this, w] { WorkerLoop(w); });
}

NodeHost::~NodeHost() { Stop(); }

void NodeHost::Stop() {
  std::shared_ptr<FrameTracer> f;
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
    std::shared_ptr<FrameTracer> f;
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
    f->Work(worker, rays_handled_);
  }
}

wire::NodeService::Stub* NodeHost::Peer(Slot k) {
  absl::MutexLock lock(&mu_);
  if (k == 0 || k >= peers_.size()) return nullptr;
  if (!peers_[k]) peers_[k] = wire::NodeService::NewStub(options_.channels(config_->peers[k - 1]));
  return peers_[k].get();
}

void NodeHost::CloseFrame(const std::shared_ptr<FrameTracer>& f) { f->Close(); }

std::shared_ptr<FrameTracer> NodeHost::CurrentFrame(uint64_t id, grpc::Status* error) {
  absl::MutexLock lock(&mu_);
  if (!frame_ || frame_->id() != id) {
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
  cfg->edit_key = in->edit_key();
  std::shared_ptr<FrameTracer> old;
  {
    absl::MutexLock lock(&mu_);
    old = std::move(frame_);
  }
  if (old) CloseFrame(old);
  absl::MutexLock lock(&mu_);
  config_ = cfg;
  placement_taken_ = false;
  state_ = std::make_unique<SlotState>(cfg->slot, cfg->slot_count);
  processor_.reset();
  peers_.clear();
  peers_.resize(cfg->slot_count + 1);
  if (options_.log)
    LogF("treeray-node", "slot %u of %u configured (scene version %llu)\n", cfg->slot,
                 cfg->slot_count, static_cast<unsigned long long>(cfg->scene_version));
  return grpc::Status::OK;
}

uint64_t PhysicalMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGESIZE);
  return pages > 0 && size > 0 ? static_cast<uint64_t>(pages) * static_cast<uint64_t>(size) : 0;
}

absl::Status NodeHost::EnsureDevice() {
  if (device_) return absl::OkStatus();
  auto dev = EmbreeDevice::Create();
  if (!dev.ok()) return dev.status();
  device_ = *dev;
  return absl::OkStatus();
}

std::shared_ptr<const NodeHost::Config> NodeHost::ClaimPlacement(grpc::Status* error) {
  absl::MutexLock lock(&mu_);
  if (!config_) {
    *error = Fail(grpc::StatusCode::FAILED_PRECONDITION, "place: node not configured");
    return nullptr;
  }
  if (placement_taken_) {
    *error = Fail(grpc::StatusCode::FAILED_PRECONDITION,
                  absl::StrCat("slot ", config_->slot, ": place: already placed (or placing) for scene version ",
                               config_->scene_version, "; a placement follows a configuration"));
    return nullptr;
  }
  placement_taken_ = true;
  return config_;
}

void NodeHost::ReleasePlacement(const std::shared_ptr<const Config>& cfg) {
  absl::MutexLock lock(&mu_);
  if (config_ == cfg) placement_taken_ = false;
}

namespace {
// Gives the claim back on every return but the one that placed.
template <typename Release>
struct ClaimGuard {
  Release release;
  bool placed = false;
  ~ClaimGuard() {
    if (!placed) release();
  }
};
template <typename Release>
ClaimGuard(Release) -> ClaimGuard<Release>;
}  // namespace

absl::StatusOr<wire::PlaceReply> NodeHost::PlaceWhole(std::shared_ptr<const ElementStore> elements) {
  grpc::Status claim;
  std::shared_ptr<const Config> cfg = ClaimPlacement(&claim);
  if (!cfg) return ToAbsl(claim);
  ClaimGuard guard{[this, cfg] { ReleasePlacement(cfg); }};
  const std::string where = absl::StrCat("slot ", cfg->slot, ": place: ");
  if (cfg->slot_count != 1 || cfg->slot != kRootSlot)
    return absl::FailedPreconditionError(where + "a whole scene is kept only by a tree of one slot");
  if (elements->size() != cfg->element_count)
    return absl::InvalidArgumentError(absl::StrCat(where, elements->size(), " elements, configured for ",
                                                   cfg->element_count));
  if (absl::Status st = EnsureDevice(); !st.ok()) return st;
  wire::PlaceReply reply;
  auto proc = SlotPlacement::KeepWhole(std::move(elements), cfg->materials.size(), device_,
                                       ShadingContext{&cfg->materials, &cfg->lights, RenderSettings{}}, cfg->ray_reach,
                                       *reply.add_slots());
  if (!proc.ok()) return absl::Status(proc.status().code(), where + std::string(proc.status().message()));
  absl::MutexLock lock(&mu_);
  if (config_ != cfg) return absl::AbortedError(where + "reconfigured while placing");
  // The slot's interval state stays empty: with no children there is
  // nothing to balance, and its summary is in the reply.
  processor_ = *std::move(proc);
  guard.placed = true;
  return reply;
}

grpc::Status NodeHost::Place(grpc::ServerContext* context, grpc::ServerReader<wire::ElementBatch>* reader,
                             wire::PlaceReply* reply) {
  const auto t0 = std::chrono::steady_clock::now();
  grpc::Status st = PlaceSlot(context, reader, reply);
  metrics_.Step("place", st, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return st;
}

grpc::Status NodeHost::PlaceSlot(grpc::ServerContext* context, grpc::ServerReader<wire::ElementBatch>* reader,
                                 wire::PlaceReply* reply) {
  grpc::Status claim;
  std::shared_ptr<const Config> cfg = ClaimPlacement(&claim);
  if (!cfg) return claim;
  ClaimGuard guard{[this, cfg] { ReleasePlacement(cfg); }};
  const std::string where = absl::StrCat("slot ", cfg->slot, ": place: ");
  SlotPlacement placement({cfg->slot, cfg->slot_count, cfg->capacity, cfg->element_count, cfg->materials.size(),
                           options_.memory_bytes > 0 ? options_.memory_bytes : PhysicalMemoryBytes()});
  const auto t0 = std::chrono::steady_clock::now();
  auto since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  wire::ElementBatch msg;
  uint64_t received = 0;
  while (reader->Read(&msg)) {
    received += msg.count();
    if (absl::Status st = placement.Add(std::move(msg)); !st.ok())
      return Fail(ToGrpc(st).error_code(), where + std::string(st.message()));
  }
  const double receive_s = since(t0);
  // A sender that gave up (the coordinator's parse failed, a parent
  // died) leaves a part of a scene: nothing of it is placed or passed on.
  if (context->IsCancelled())
    return Fail(grpc::StatusCode::CANCELLED, where + "the sender cancelled; nothing placed");
  if (cfg->slot == kRootSlot && received != cfg->element_count)
    return Fail(grpc::StatusCode::INVALID_ARGUMENT, absl::StrCat(where, received, " elements received, configured for ",
                                                                 cfg->element_count, "; nothing placed"));
  if (absl::Status st = placement.Balance(); !st.ok())
    return Fail(ToGrpc(st).error_code(), where + std::string(st.message()));
  const double balance_s = since(t0) - receive_s;

  // The children's shares go down while this slot builds its intersector.
  struct ChildCall {
    Slot slot = 0;
    grpc::Status status;
    wire::PlaceReply reply;
  };
  ChildCall calls[2];
  std::vector<std::thread> senders;
  for (int side = 0; side < 2; ++side) {
    if (!placement.HasChild(side)) continue;
    const Slot child = side == kLeftSide ? LeftSlot(cfg->slot) : RightSlot(cfg->slot);
    calls[side].slot = child;
    senders.emplace_back([this, &calls, &placement, side, child] {
      wire::NodeService::Stub* stub = Peer(child);
      if (stub == nullptr) {
        calls[side].status = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no channel");
        return;
      }
      grpc::ClientContext ctx;
      auto writer = stub->Place(&ctx, &calls[side].reply);
      placement.ForEachChildBatch(side, kElementsPerMessage,
                                  [&writer](const wire::ElementBatch& b) { return writer->Write(b); });
      writer->WritesDone();
      calls[side].status = writer->Finish();
    });
  }
  std::shared_ptr<const Processor> processor;
  absl::Status built = EnsureDevice();
  if (built.ok()) {
    auto proc = placement.Build(device_, ShadingContext{&cfg->materials, &cfg->lights, RenderSettings{}}, cfg->ray_reach);
    if (proc.ok()) processor = *std::move(proc);
    built = proc.status();
  }
  const double build_s = since(t0) - receive_s - balance_s;
  for (std::thread& t : senders) t.join();
  if (options_.log)
    LogF("treeray-node",
                 "slot %u: placed: %llu elements received in %.2f s, balanced in %.2f s, built in "
                 "%.2f s, children done at %.2f s\n",
                 cfg->slot, static_cast<unsigned long long>(received), receive_s, balance_s, build_s, since(t0));
  if (!built.ok()) return Fail(grpc::StatusCode::INTERNAL, where + std::string(built.message()));
  for (const ChildCall& call : calls) {
    if (call.slot == 0) continue;
    if (!call.status.ok())
      return Fail(call.status.error_code(), absl::StrCat(where, "slot ", call.slot, " at ", cfg->peers[call.slot - 1],
                                                         ": ", call.status.error_message()));
    for (const wire::SlotSummary& s : call.reply.slots()) *reply->add_slots() = s;
  }
  placement.Summarize(*reply->add_slots());
  absl::MutexLock lock(&mu_);
  if (config_ != cfg) return Fail(grpc::StatusCode::ABORTED, where + "reconfigured while placing");
  state_ = placement.TakeState();
  processor_ = std::move(processor);
  guard.placed = true;
  return grpc::Status::OK;
}

grpc::Status NodeHost::StartFrame(grpc::ServerContext*, const wire::FrameSetup* setup, wire::Empty*) {
  std::shared_ptr<const Config> cfg;
  std::shared_ptr<const Processor> processor;
  std::shared_ptr<FrameTracer> old;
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
  FrameTracer::Setup fs;
  fs.id = setup->frame();
  fs.slot = cfg->slot;
  fs.slot_count = cfg->slot_count;
  fs.camera_slot = setup->camera_slot();
  fs.settings = *settings;
  fs.c_boxes = std::move(boxes);
  fs.processor = processor;
  fs.materials = &cfg->materials;
  fs.lights = &cfg->lights;
  fs.owner = cfg;
  fs.element_count = setup->element_count() > 0 ? setup->element_count() : cfg->element_count;
  fs.peers = [this](Slot k) { return Peer(k); };
  fs.workers = threads_;
  auto f = std::make_shared<FrameTracer>(std::move(fs));
  // The frame before goes after the lock is let go: its last reference
  // closes its links, which waits on their streams (and a worker sending on
  // them takes this lock for a peer's stub: TSan's lock-order report).
  std::shared_ptr<FrameTracer> previous;
  absl::MutexLock lock(&mu_);
  if (stopping_) return Fail(grpc::StatusCode::UNAVAILABLE, where + "node is stopping");
  previous = std::move(latest_);
  frame_ = f;
  latest_ = f;
  ++frame_generation_;
  if (options_.log)
    LogF("treeray-node", "slot %u: frame %llu started\n", cfg->slot,
                 static_cast<unsigned long long>(f->id()));
  return grpc::Status::OK;
}

grpc::Status NodeHost::Poll(grpc::ServerContext*, const wire::FrameQuery* query, wire::FrameState* state) {
  grpc::Status error;
  std::shared_ptr<FrameTracer> f = CurrentFrame(query->frame(), &error);
  if (!f) return error;
  const FrameTracer::State st = f->Poll(query->cluster_in_flight());
  state->set_frame(f->id());
  state->set_handled(st.handled);
  state->set_sent(st.sent);
  state->set_issuing_done(st.issuing_done);
  state->set_pixels_issued(st.pixels_issued);
  state->set_rays_traced(st.rays_traced);
  if (!st.error.ok()) state->set_error(std::string(st.error.message()));
  return grpc::Status::OK;
}

grpc::Status NodeHost::CollectFrame(grpc::ServerContext*, const wire::FrameQuery* query,
                                    grpc::ServerWriter<wire::FrameOutput>* writer) {
  grpc::Status error;
  std::shared_ptr<FrameTracer> f = CurrentFrame(query->frame(), &error);
  if (!f) return error;
  CloseFrame(f);
  metrics_.Frame(f->counters(), f->traffic(), f->seconds(), f->error());
  if (absl::Status st = f->error(); !st.ok()) return ToGrpc(st);
  bool ok = true;
  f->film().ForEachTile([&](uint32_t first, const ExactSum* sums, uint32_t count) {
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
  stats.set_slot(f->slot());
  stats.set_first_pixel_seconds(f->first_pixel_seconds());
  ToWire(f->counters(), *stats.mutable_counters());
  const std::vector<LinkTraffic> traffic = f->traffic();
  for (size_t to = 0; to < traffic.size(); ++to)
    if (!traffic[to].Empty()) ToWire(f->slot(), static_cast<Slot>(to), traffic[to], *stats.add_links());
  if (ok) writer->Write(out);
  return grpc::Status::OK;
}

grpc::Status NodeHost::AbortFrame(grpc::ServerContext*, const wire::FrameQuery* query, wire::Empty*) {
  std::shared_ptr<FrameTracer> f;
  {
    absl::MutexLock lock(&mu_);
    if (!frame_ || frame_->id() != query->frame()) return grpc::Status::OK;
    f = std::move(frame_);
  }
  CloseFrame(f);
  return grpc::Status::OK;
}

std::string NodeHost::MetricsText() {
  NodeMetrics::Gauges g;
  {
    absl::MutexLock lock(&mu_);
    if (config_) {
      g.slot = config_->slot;
      g.slot_count = config_->slot_count;
      g.capacity = config_->capacity;
    }
    if (processor_) {
      g.elements = processor_->size();
      g.store_bytes = processor_->elements().HeapBytes();
    }
  }
  g.rays_handled = rays_handled_.load();
  g.memory = RecentProcessMemory();
  return metrics_.Text(g);
}

grpc::Status NodeHost::GetStatus(grpc::ServerContext*, const wire::Empty*, wire::NodeStatus* status) {
  const ProcessMemory memory = RecentProcessMemory();  // not under mu_: the tracers take it
  status->set_resident_bytes(memory.resident_bytes);
  status->set_heap_in_use_bytes(memory.heap_in_use_bytes);
  status->set_heap_free_bytes(memory.heap_free_bytes);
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
  std::shared_ptr<FrameTracer> f;
  {
    absl::MutexLock lock(&mu_);
    f = frame_;
  }
  if (!f) return new RefusedStream(Fail(grpc::StatusCode::FAILED_PRECONDITION, "exchange: no frame is running here"));
  // The stream holds the frame; closing the frame resumes a paused one.
  return f->NewReader(summary, f);
}

}  // namespace treeray

// ------------------------------------------------------------------ edits

namespace treeray {

struct NodeHost::EditHold {
  std::shared_ptr<const Config> config;
  std::shared_ptr<const Config> new_config;  // set when the edit changes it
  std::shared_ptr<const Processor> processor;
  std::unique_ptr<SlotState> state;
  std::string where;  // "slot 3: edit: "
};

absl::StatusOr<NodeHost::EditHold> NodeHost::HoldForEdit(const char* step, uint64_t key) {
  absl::MutexLock lock(&mu_);
  if (!config_ || !processor_ || !state_)
    return absl::FailedPreconditionError(absl::StrCat(step, ": node holds no scene"));
  if (key == 0 || key != config_->edit_key)
    return absl::PermissionDeniedError(absl::StrCat("slot ", config_->slot, ": ", step,
                                                    ": the edit key is not this configuration's (edits come from "
                                                    "the coordinator that placed the scene)"));
  EditHold h;
  h.config = config_;
  h.processor = processor_;
  h.state = std::move(state_);
  h.where = absl::StrCat("slot ", config_->slot, ": ", step, ": ");
  return h;
}

void NodeHost::Summarize(const SlotState& state, wire::SlotSummary& out) {
  out.set_slot(state.slot());
  ToWire(state.size() > 0 ? state.CBox() : Box(), *out.mutable_c_box());
  ToWire(state.SubtreeBox(), *out.mutable_subtree_box());
  out.set_elements(state.size());
  out.set_subtree_elements(state.SubtreeCount());
}

absl::StatusOr<std::shared_ptr<const Processor>> NodeHost::BuildFor(const EditHold& hold, const SlotEdit& edit) {
  const std::shared_ptr<const Config>& cfg = hold.new_config ? hold.new_config : hold.config;
  const ShadingContext shading{&cfg->materials, &cfg->lights, RenderSettings{}};
  absl::StatusOr<std::unique_ptr<Processor>> proc;
  if (hold.processor != nullptr) {
    proc = Processor::Edited(*hold.processor, edit.gone(), edit.Store(), shading);
  } else {
    if (absl::Status st = EnsureDevice(); !st.ok()) return st;
    proc = Processor::Create(device_, edit.Store(), shading, cfg->ray_reach);
  }
  if (!proc.ok()) return proc.status();
  return std::shared_ptr<const Processor>(*std::move(proc));
}

absl::Status NodeHost::Release(EditHold& hold, SlotEdit& edit, Rebuilds* rebuilt,
                               absl::StatusOr<std::shared_ptr<const Processor>> prebuilt, uint64_t prebuilt_at) {
  std::shared_ptr<const Processor> processor = hold.processor;
  absl::Status built;
  if (edit.changed()) {
    // Only a slot whose elements changed builds its intersector again.
    if (!prebuilt.ok() || *prebuilt == nullptr || prebuilt_at != edit.changes()) prebuilt = BuildFor(hold, edit);
    if (prebuilt.ok()) {
      processor = *std::move(prebuilt);
      ++rebuilt->slots;
      rebuilt->elements += processor->intersector().built();
    }
    built = prebuilt.status();
  }
  absl::MutexLock lock(&mu_);
  if (config_ != hold.config) return absl::AbortedError(hold.where + "reconfigured while editing");
  // The state goes back also when the intersector failed: it and the
  // store then disagree, which Inspect reports and a placement repairs.
  state_ = std::move(hold.state);
  processor_ = std::move(processor);
  if (hold.new_config) {
    retired_configs_.push_back(config_);
    config_ = hold.new_config;
  }
  if (edit.changed()) ++edits_applied_;
  return built.ok() ? absl::OkStatus() : absl::InternalError(hold.where + std::string(built.message()));
}

absl::Status NodeHost::RepairRules(const Config& cfg, SlotState& s, SlotEdit& edit,
                                   google::protobuf::RepeatedPtrField<wire::SlotSummary>* slots, uint64_t* transfers,
                                   Rebuilds* rebuilt) {
  // As IntervalTree::Repair: only a shrinking C breaks a rule (C.lo at or
  // past R.lo, C.hi at or below L.hi), and an empty C over a non-empty
  // subtree is refilled; each time the element that defines R.lo (or
  // L.hi) comes up from the child's subtree, which leaves this slot's
  // subtree, and so everything above it, unchanged.
  while (const std::optional<int> pull = s.RepairSide()) {
    const int side = *pull;
    const Slot child = side == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    wire::NodeService::Stub* stub = Peer(child);
    if (stub == nullptr) return absl::FailedPreconditionError(absl::StrCat("no channel to slot ", child));
    wire::ExtremeRequest q;
    q.set_axis(static_cast<uint32_t>(s.axis()));
    q.set_least_lo(side == kRightSide);
    q.set_take(true);
    q.set_edit_key(cfg.edit_key);
    wire::ExtremeReply got;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
    const grpc::Status st = stub->Extreme(&ctx, q, &got);
    if (!st.ok())
      return absl::Status(ToAbsl(st).code(), absl::StrCat("slot ", child, " at ", cfg.peers[child - 1], ": repair: ",
                                                          st.error_message()));
    for (const wire::SlotSummary& sum : got.slots()) {
      *slots->Add() = sum;
      if (sum.slot() != child) continue;
      auto box = FromWire(sum.subtree_box(), "subtree_box");
      if (!box.ok()) return box.status();
      s.SetChildSummary(side, *box, sum.subtree_elements());
    }
    *transfers += got.transfers();
    rebuilt->AddFrom(got);
    if (!got.found()) return absl::OkStatus();
    absl::Status added = DecodeElements(got.element(), kNoElement, cfg.materials.size(),
                                        [&](ElementId id, const Element& e, absl::string_view) {
                                          edit.Add(id, e);
                                          return absl::OkStatus();
                                        });
    if (!added.ok()) return added;
    ++*transfers;
  }
  return absl::OkStatus();
}

grpc::Status NodeHost::Edit(grpc::ServerContext*, const wire::EditBatch* in, wire::EditReply* reply) {
  const auto t0 = std::chrono::steady_clock::now();
  grpc::Status st = EditSlot(in, reply);
  metrics_.Step("edit", st, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return st;
}

grpc::Status NodeHost::EditSlot(const wire::EditBatch* in, wire::EditReply* reply) {
  absl::MutexLock serial(&edit_mu_);
  // The slot's store and BVH are made again here and the ones before
  // freed: glibc keeps what each thread's arena freed unless told, and a
  // node's resident set would grow with every edit. Runs last, after
  // everything of the edit is gone.
  bool trim = false;
  absl::Cleanup trim_at_end = [&trim] {
    if (trim) malloc_trim(0);
  };
  auto held = HoldForEdit("edit", in->edit_key());
  if (!held.ok()) return ToGrpc(held.status());
  EditHold& hold = *held;
  const Config& cfg = *hold.config;
  SlotState& state = *hold.state;
  SlotEdit edit(state, hold.processor);
  Rebuilds rebuilt;
  // The intersector built beside the children's edits (step 6).
  absl::StatusOr<std::shared_ptr<const Processor>> prebuilt = nullptr;
  uint64_t prebuilt_at = 0;
  std::thread builder;
  // Every early return puts the state back as it is by then.
  auto finish = [&](absl::Status st) {
    if (builder.joinable()) builder.join();
    // The summary is read before the state goes back (a Configure may
    // replace it the moment it is back).
    wire::SlotSummary own;
    Summarize(state, own);
    absl::Status released = Release(hold, edit, &rebuilt, std::move(prebuilt), prebuilt_at);
    trim = edit.changed();
    if (st.ok()) st = released;
    if (!st.ok()) return grpc::Status(ToGrpc(st).error_code(), std::string(st.message()));
    rebuilt.AddTo(*reply);
    *reply->add_slots() = std::move(own);
    return grpc::Status::OK;
  };
  auto bad = [&](const std::string& what) { return finish(absl::InvalidArgumentError(hold.where + what)); };
  if (in->element_count() == 0 && (in->inserts().count() > 0 || in->renumber_size() > 0))
    return bad("element_count is 0");
  // 1. What leaves: held here, or sent on towards every child whose
  //    interval may hold it (the stored summaries only ever cover more
  //    than the children hold).
  wire::EditBatch down[2];
  absl::flat_hash_map<ElementId, int> asked;  // removal -> children asked
  for (const wire::ElementRemoval& r : in->removals()) {
    auto box = FromWire(r.box(), "removals.box");
    if (!box.ok()) return bad(std::string(box.status().message()));
    if (edit.Remove(r.id())) continue;
    const SlotState::Where w = state.MayHold(*box);
    int sent = 0;
    for (int side = 0; side < 2; ++side)
      if ((side == kLeftSide ? w.left : w.right) && state.HasChild(side)) {
        *down[side].add_removals() = r;
        ++sent;
      }
    if (sent == 0) reply->add_not_found(r.id());
    else asked[r.id()] += sent;
  }
  // 1b. What changes shape in place: kept where it is held, or sent on
  //     towards its holder while this slot's rules hold with the new box
  //     in that child's hull (the child's true hull after the move lies
  //     within); else it enters this C (which breaks no rule here or above:
  //     every slot above checked the same box) and only the removal goes on.
  std::vector<std::pair<ElementId, Element>> moved;  // new id, element: for C after renumbering
  {
    std::vector<std::pair<ElementId, Element>> news;
    absl::Status decoded = DecodeElements(in->moved(), in->element_count() > 0 ? in->element_count() : cfg.element_count,
                                          cfg.materials.size(), [&](ElementId id, const Element& e, absl::string_view) {
                                            news.emplace_back(id, e);
                                            return absl::OkStatus();
                                          });
    if (!decoded.ok()) return bad(absl::StrCat("moved: ", decoded.message()));
    if (news.size() != static_cast<size_t>(in->move_from_size())) return bad("moved and move_from differ in length");
    std::vector<uint32_t> move_down[2];  // indexes into news
    for (size_t i = 0; i < news.size(); ++i) {
      const wire::ElementRemoval& r = in->move_from(static_cast<int>(i));
      auto box = FromWire(r.box(), "move_from.box");
      if (!box.ok()) return bad(std::string(box.status().message()));
      if (edit.Remove(r.id())) {
        moved.push_back(std::move(news[i]));
        continue;
      }
      const SlotState::Where w = state.MayHold(*box);
      const bool left = w.left && state.HasChild(kLeftSide), right = w.right && state.HasChild(kRightSide);
      if (!left && !right) {
        reply->add_not_found(r.id());
        continue;
      }
      int side = left ? kLeftSide : kRightSide;
      bool below = left != right;
      const Box now = PaddedBox(news[i].second.Bounds());
      if (below) {
        Interval l = state.ChildInterval(kLeftSide), rr = state.ChildInterval(kRightSide);
        (side == kLeftSide ? l : rr).Extend(AxisInterval(now, state.axis()));
        below = RulesHold(state.C(), l, rr);
      }
      if (below) {
        // The child's summary covers the new box from here on, so that
        // the next move's check and balancing see it (its reply gives
        // the true hull).
        Box grown = state.ChildBox(side);
        grown.Extend(now);
        state.SetChildSummary(side, grown, state.ChildCount(side));
        move_down[side].push_back(static_cast<uint32_t>(i));
        continue;
      }
      for (int s2 = 0; s2 < 2; ++s2)
        if (s2 == kLeftSide ? left : right) {
          *down[s2].add_removals() = r;
          ++asked[r.id()];
        }
      moved.push_back(std::move(news[i]));
    }
    for (int side = 0; side < 2; ++side) {
      ElementBatchWriter w;
      for (uint32_t i : move_down[side]) {
        *down[side].add_move_from() = in->move_from(static_cast<int>(i));
        w.Add(news[i].first, news[i].second);
        ++asked[in->move_from(static_cast<int>(i)).id()];
      }
      *down[side].mutable_moved() = w.Take();
    }
  }
  // 2. Kept ids as they are after the edit.
  std::vector<IdRange> ranges;
  for (const wire::IdRange& r : in->renumber()) {
    if (!ranges.empty() && r.first() < ranges.back().first + ranges.back().count)
      return bad("renumber ranges overlap or are out of order");
    if (uint64_t{r.to()} + r.count() > in->element_count()) return bad("a renumber range ends past element_count");
    ranges.push_back({r.first(), r.count(), r.to()});
  }
  if (absl::Status st = edit.Renumber(ranges); !st.ok()) return finish(absl::InternalError(hold.where + std::string(st.message())));
  // 3. New lights, and the scene's element count, in the configuration.
  if (in->set_lights() || in->element_count() != cfg.element_count) {
    auto next = std::make_shared<Config>(cfg);
    if (in->element_count() > 0) next->element_count = in->element_count();
    if (in->set_lights()) {
      next->lights.clear();
      for (int i = 0; i < in->lights_size(); ++i) {
        auto l = FromWire(in->lights(i), i);
        if (!l.ok()) return bad(std::string(l.status().message()));
        next->lights.push_back(*l);
      }
    }
    hold.new_config = std::move(next);
  }
  // 4. What enters: into this slot's C area.
  const uint32_t element_count = in->element_count() > 0 ? in->element_count() : cfg.element_count;
  absl::Status inserted = DecodeElements(in->inserts(), element_count, cfg.materials.size(),
                                         [&](ElementId id, const Element& e, absl::string_view) {
                                           if (state.BoxOf(id) != nullptr)
                                             return absl::InvalidArgumentError(absl::StrCat("element ", id, " is already held"));
                                           edit.Add(id, e);
                                           return absl::OkStatus();
                                         });
  if (!inserted.ok()) return bad(absl::StrCat("inserts: ", inserted.message()));
  for (auto& [id, e] : moved) {
    if (state.BoxOf(id) != nullptr) return bad(absl::StrCat("moved: element ", id, " is already held"));
    edit.Add(id, e);
  }
  // 5. Balancing, as placement: the slot's extremes towards the less full
  //    child while it holds more than its capacity and a move keeps every rule.
  uint64_t transfers = 0;
  ElementBatchWriter out[2];
  while (auto m = state.ChooseMove(cfg.capacity)) {
    const Box b = *state.BoxOf(m->id);
    auto e = edit.Take(m->id);
    if (!e.ok()) return finish(absl::InternalError(hold.where + std::string(e.status().message())));
    Box grown = state.ChildBox(m->side);
    grown.Extend(b);
    state.SetChildSummary(m->side, grown, state.ChildCount(m->side) + 1);
    out[m->side].Add(m->id, *e);
    ++transfers;
  }
  // 6. The children's shares, at once, while this slot builds its
  //    intersector over what it holds now (a repair below may change it
  //    again; then it is built once more).
  if (edit.changed()) {
    prebuilt_at = edit.changes();
    builder = std::thread([this, &hold, &edit, &prebuilt] { prebuilt = BuildFor(hold, edit); });
  }
  wire::EditReply answers[2];
  grpc::Status calls[2];
  Slot children[2] = {0, 0};
  std::vector<std::thread> senders;
  for (int side = 0; side < 2; ++side) {
    if (!state.HasChild(side)) continue;
    wire::EditBatch& d = down[side];
    if (d.removals_size() == 0 && d.move_from_size() == 0 && out[side].count() == 0 && !in->everywhere()) continue;
    *d.mutable_inserts() = out[side].Take();
    *d.mutable_renumber() = in->renumber();
    d.set_element_count(in->element_count());
    d.set_set_lights(in->set_lights());
    *d.mutable_lights() = in->lights();
    d.set_everywhere(in->everywhere());
    d.set_edit_key(in->edit_key());
    children[side] = side == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    senders.emplace_back([this, &d, &answers, &calls, &children, side] {
      wire::NodeService::Stub* stub = Peer(children[side]);
      if (stub == nullptr) {
        calls[side] = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no channel");
        return;
      }
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(10));
      calls[side] = stub->Edit(&ctx, d, &answers[side]);
    });
  }
  for (std::thread& t : senders) t.join();
  for (int side = 0; side < 2; ++side) {
    if (children[side] == 0) continue;
    const Slot child = children[side];
    if (!calls[side].ok())
      return finish(absl::Status(ToAbsl(calls[side]).code(),
                                 absl::StrCat(hold.where, "slot ", child, " at ", cfg.peers[child - 1], ": ",
                                              calls[side].error_message())));
    for (const wire::SlotSummary& sum : answers[side].slots()) {
      *reply->add_slots() = sum;
      if (sum.slot() != child) continue;
      auto box = FromWire(sum.subtree_box(), "subtree_box");
      if (!box.ok()) return finish(box.status());
      state.SetChildSummary(side, *box, sum.subtree_elements());
    }
    transfers += answers[side].transfers();
    rebuilt.AddFrom(answers[side]);
    for (uint32_t id : answers[side].not_found())
      if (--asked[id] == 0) reply->add_not_found(id);
  }
  if (builder.joinable()) builder.join();
  // 7. What this slot's removals and balancing took from C.
  absl::Status repaired = RepairRules(cfg, state, edit, reply->mutable_slots(), &transfers, &rebuilt);
  reply->set_transfers(transfers);
  if (!repaired.ok()) return finish(absl::Status(repaired.code(), hold.where + std::string(repaired.message())));
  return finish(absl::OkStatus());
}

grpc::Status NodeHost::Extreme(grpc::ServerContext*, const wire::ExtremeRequest* q, wire::ExtremeReply* reply) {
  absl::MutexLock serial(&edit_mu_);
  // The slot's store and BVH are made again here and the ones before
  // freed: glibc keeps what each thread's arena freed unless told, and a
  // node's resident set would grow with every edit. Runs last, after
  // everything of the edit is gone.
  bool trim = false;
  absl::Cleanup trim_at_end = [&trim] {
    if (trim) malloc_trim(0);
  };
  auto held = HoldForEdit("extreme", q->edit_key());
  if (!held.ok()) return ToGrpc(held.status());
  EditHold& hold = *held;
  const Config& cfg = *hold.config;
  SlotState& state = *hold.state;
  SlotEdit edit(state, hold.processor);
  Rebuilds rebuilt;
  auto finish = [&](absl::Status st) {
    wire::SlotSummary own;
    Summarize(state, own);
    absl::Status released = Release(hold, edit, &rebuilt);
    trim = edit.changed();
    if (st.ok()) st = released;
    if (!st.ok()) return grpc::Status(ToGrpc(st).error_code(), std::string(st.message()));
    rebuilt.AddTo(*reply);
    if (q->take()) *reply->add_slots() = std::move(own);
    return grpc::Status::OK;
  };
  if (q->axis() > 2) return finish(absl::InvalidArgumentError(hold.where + "axis must be 0, 1 or 2"));
  const int axis = static_cast<int>(q->axis());
  const bool least = q->least_lo();
  // The best of this subtree, pruned by the children's boxes, ties to the
  // lower id (IntervalTree::TakeExtreme).
  std::optional<TreeElement> own = state.Extreme(axis, least);
  bool found = own.has_value();
  double value = found ? (least ? own->box.lo[axis] : own->box.hi[axis]) : 0;
  ElementId id = found ? own->id : kNoElement;
  int where = -1;  // -1 = here, else the child's side
  for (int side = 0; side < 2; ++side) {
    if (state.ChildCount(side) == 0) continue;
    const Box& cb = state.ChildBox(side);
    const double bound = least ? cb.lo[axis] : cb.hi[axis];
    if (found && (least ? bound > value : bound < value)) continue;
    const Slot child = side == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    wire::NodeService::Stub* stub = Peer(child);
    if (stub == nullptr) return finish(absl::FailedPreconditionError(absl::StrCat(hold.where, "no channel to slot ", child)));
    wire::ExtremeRequest peek = *q;
    peek.set_take(false);
    wire::ExtremeReply got;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
    const grpc::Status st = stub->Extreme(&ctx, peek, &got);
    if (!st.ok())
      return finish(absl::Status(ToAbsl(st).code(), absl::StrCat(hold.where, "slot ", child, ": ", st.error_message())));
    if (!got.found()) continue;
    if (!found || (least ? got.value() < value : got.value() > value) || (got.value() == value && got.id() < id)) {
      found = true;
      value = got.value();
      id = got.id();
      where = side;
    }
  }
  reply->set_found(found);
  reply->set_value(value);
  reply->set_id(id);
  if (!q->take() || !found) return finish(absl::OkStatus());
  uint64_t transfers = 0;
  if (where < 0) {
    auto e = edit.Take(id);
    if (!e.ok()) return finish(absl::InternalError(hold.where + std::string(e.status().message())));
    ElementBatchWriter w;
    w.Add(id, *e);
    *reply->mutable_element() = w.Take();
    absl::Status repaired = RepairRules(cfg, state, edit, reply->mutable_slots(), &transfers, &rebuilt);
    reply->set_transfers(transfers);
    return finish(repaired.ok() ? repaired : absl::Status(repaired.code(), hold.where + std::string(repaired.message())));
  }
  const Slot child = where == kLeftSide ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
  wire::ExtremeReply got;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  const grpc::Status st = Peer(child)->Extreme(&ctx, *q, &got);
  if (!st.ok())
    return finish(absl::Status(ToAbsl(st).code(), absl::StrCat(hold.where, "slot ", child, ": ", st.error_message())));
  if (!got.found() || got.id() != id)
    return finish(absl::InternalError(absl::StrCat(hold.where, "slot ", child, " gave element ", got.id(),
                                                   " where it offered ", id)));
  for (const wire::SlotSummary& sum : got.slots()) {
    *reply->add_slots() = sum;
    if (sum.slot() != child) continue;
    auto box = FromWire(sum.subtree_box(), "subtree_box");
    if (!box.ok()) return finish(box.status());
    state.SetChildSummary(where, *box, sum.subtree_elements());
  }
  *reply->mutable_element() = got.element();
  reply->set_transfers(got.transfers());
  rebuilt.AddFrom(got);
  return finish(absl::OkStatus());
}

grpc::Status NodeHost::Inspect(grpc::ServerContext* ctx, const wire::Empty* empty, wire::NodeStatus* status) {
  if (grpc::Status st = GetStatus(ctx, empty, status); !st.ok()) return st;
  absl::MutexLock serial(&edit_mu_);
  absl::MutexLock lock(&mu_);
  status->set_edits(edits_applied_);
  if (!state_) return grpc::Status::OK;
  const SlotState& s = *state_;
  ToWire(s.size() > 0 ? s.CBox() : Box(), *status->mutable_c_box());
  for (int side = 0; side < 2; ++side) {
    ToWire(s.ChildBox(side), *status->add_child_boxes());
    status->add_child_counts(s.ChildCount(side));
  }
  status->set_violation(s.Violation());
  // A tree of one slot keeps its scene whole with no state until an edit.
  bool matches = processor_ != nullptr;
  if (matches) {
    const ElementStore& st = processor_->elements();
    uint64_t sum = 0, squares = 0;
    for (size_t i = 0; i < st.size(); ++i) {
      const uint64_t v = uint64_t{st.id(i)} + 1;
      sum += v;
      squares += v * v;
    }
    status->set_id_sum(sum);
    status->set_id_square_sum(squares);
    if (s.size() > 0 || st.size() == 0) {
      matches = st.size() == s.size();
      for (size_t i = 0; i < st.size() && matches; ++i) {
        const Box* b = s.BoxOf(st.id(i));
        const Box p = PaddedBox(st.Bounds(i));
        matches = b != nullptr && b->lo == p.lo && b->hi == p.hi;
      }
    }
  }
  status->set_store_matches(matches);
  return grpc::Status::OK;
}

}  // namespace treeray
