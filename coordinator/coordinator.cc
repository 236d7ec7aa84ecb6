#include "coordinator/coordinator.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <thread>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/interval_tree.h"
#include "common/scene_loader.h"
#include "common/status_macros.h"
#include "common/tree_slots.h"
#include "node/film.h"
#include "node/grpc_status.h"
#include "node/placement.h"
#include "node/scene_wire.h"
#include "node/transport.h"
#include "common/log_line.h"

namespace treeray {
namespace {

using Clock = std::chrono::steady_clock;
constexpr int kElementsPerMessage = 4096;
constexpr uint32_t kPixelsPerImageTile = 1 << 16;

double Seconds(Clock::time_point since) { return std::chrono::duration<double>(Clock::now() - since).count(); }

}  // namespace

Coordinator::Coordinator(CoordinatorOptions options) : options_(std::move(options)) {
  absl::MutexLock lock(&mu_);
  members_.resize(options_.nodes);
}

std::unique_ptr<grpc::ClientContext> Coordinator::Context(absl::Duration deadline) const {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(absl::ToChronoTime(absl::Now() + deadline));
  return ctx;
}

namespace {

// One unary RPC to many slots at once and a wait for every answer: a
// frame's start and each poll cost one round trip, not one per slot.
// `start(k, ctx, cq)` begins slot k's call on `cq` (a stub's Async*).
// The answers are taken from a completion queue on this thread, so every
// reply is parsed here: nothing of ours runs on gRPC's threads (and
// ThreadSanitizer has no handoff to miss).
template <typename Reply, typename Start>
std::vector<grpc::Status> CallEach(const std::vector<Slot>& slots, std::vector<std::unique_ptr<grpc::ClientContext>> ctxs,
                                   std::vector<Reply>& replies, Start start) {
  const size_t m = slots.size();
  std::vector<grpc::Status> status(m);
  replies.assign(m, Reply());
  grpc::CompletionQueue cq;
  std::vector<std::unique_ptr<grpc::ClientAsyncResponseReader<Reply>>> calls(m);
  for (size_t i = 0; i < m; ++i) {
    calls[i] = start(slots[i], ctxs[i].get(), &cq);
    calls[i]->Finish(&replies[i], &status[i], reinterpret_cast<void*>(i));
  }
  void* tag = nullptr;
  bool ok = false;
  // Every call ends (each has a deadline in its context), so this takes m tags.
  for (size_t done = 0; done < m && cq.Next(&tag, &ok); ++done) {
  }
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

}  // namespace

std::vector<std::unique_ptr<grpc::ClientContext>> Coordinator::Contexts(size_t count, absl::Duration deadline) const {
  std::vector<std::unique_ptr<grpc::ClientContext>> out;
  for (size_t i = 0; i < count; ++i) out.push_back(Context(deadline));
  return out;
}

std::string Coordinator::Where(Slot k) const {
  absl::MutexLock lock(&mu_);
  const std::string& a = k >= 1 && k <= members_.size() ? members_[k - 1].address : std::string();
  return absl::StrCat("slot ", k, " (", a.empty() ? "not registered" : a, ")");
}

absl::Status NodeStepError(const std::string& where, const std::string& step, const grpc::Status& st) {
  const absl::StatusCode code = ToAbsl(st).code();
  if (code == absl::StatusCode::kUnavailable || code == absl::StatusCode::kDeadlineExceeded)
    return absl::UnavailableError(absl::StrCat(where, " is unreachable (", step, "): ", st.error_message()));
  return absl::Status(code, absl::StrCat(where, ": ", step, ": ", st.error_message()));
}

absl::Status Coordinator::NodeError(Slot k, const std::string& step, const grpc::Status& st) const {
  return NodeStepError(Where(k), step, st);
}

absl::StatusOr<Slot> Coordinator::Register(const std::string& address, Slot wanted, uint64_t memory_bytes) {
  if (address.empty()) return absl::InvalidArgumentError("register: empty address");
  absl::MutexLock lock(&mu_);
  const Slot n = static_cast<Slot>(members_.size());
  if (wanted > n)
    return absl::InvalidArgumentError(absl::StrCat("register: slot ", wanted, " is not a slot of this ", n,
                                                   "-node tree (", address, ")"));
  const absl::Time now = absl::Now();
  if (wanted == 0) {
    for (Slot k = 1; k <= n && wanted == 0; ++k)
      if (members_[k - 1].address == address) wanted = k;  // the same node again
    for (Slot k = 1; k <= n && wanted == 0; ++k)
      if (members_[k - 1].address.empty()) wanted = k;
    if (wanted == 0) {
      // Every slot is taken: a spare, until a frame loses a node.
      DropQuietSpares(now);
      auto it = std::find_if(spares_.begin(), spares_.end(), [&](const Member& m) { return m.address == address; });
      if (it == spares_.end()) {
        Member& m = spares_.emplace_back();
        m.address = address;
        m.stub = wire::NodeService::NewStub(options_.channels(address));
        it = spares_.end() - 1;
        if (options_.log) LogF("treeray-coordinator", "spare registered at %s\n", address.c_str());
      }
      it->memory_bytes = memory_bytes;
      it->last_seen = now;
      return 0;
    }
  }
  // A spare that names a slot leaves the spares.
  std::erase_if(spares_, [&](const Member& m) { return m.address == address; });
  Member& m = members_[wanted - 1];
  m.memory_bytes = memory_bytes;
  m.last_seen = now;
  if (m.address == address) return wanted;  // a heartbeat: nothing changed
  if (options_.log)
    LogF("treeray-coordinator", "slot %u %s %s\n", wanted,
                 m.address.empty() ? "registered at" : "re-registered at", address.c_str());
  m.address = address;
  m.stub = wire::NodeService::NewStub(options_.channels(address));
  m.placed_version = 0;  // a (re)started node holds nothing
  return wanted;
}

void Coordinator::DropQuietSpares(absl::Time now) {
  const absl::Time stale = now - options_.heartbeat_timeout;
  std::erase_if(spares_, [&](const Member& m) { return m.last_seen < stale; });
}

std::optional<wire::SceneInfo> Coordinator::SceneWithFingerprint(uint64_t fingerprint) const {
  absl::MutexLock lock(&mu_);
  if (!scene_ || fingerprint_ == 0 || fingerprint_ != fingerprint) return std::nullopt;
  return scene_info_;
}

void Coordinator::LoadScene(std::shared_ptr<const SceneSource> scene, uint64_t fingerprint, wire::SceneInfo info) {
  absl::MutexLock lock(&mu_);
  fingerprint_ = fingerprint;
  scene_info_ = info;
  scene_ = std::move(scene);
  ++scene_version_;
}

void Coordinator::LoadScene(Scene scene, std::optional<Vec3> origin) {
  auto source = SceneSource::FromScene(std::move(scene), origin);
  absl::MutexLock lock(&mu_);
  fingerprint_ = 0;
  scene_ = std::move(source);
  ++scene_version_;
}

absl::Status Coordinator::CheckMembers() const {
  absl::MutexLock lock(&mu_);
  std::vector<std::string> missing;
  for (size_t i = 0; i < members_.size(); ++i)
    if (members_[i].address.empty()) missing.push_back(absl::StrCat(i + 1));
  if (!missing.empty())
    return absl::UnavailableError(absl::StrCat("cluster has ", members_.size() - missing.size(), " of ",
                                               members_.size(), " nodes; slots not registered: ",
                                               absl::StrJoin(missing, ", ")));
  if (!scene_) return absl::FailedPreconditionError("no scene is loaded");
  return absl::OkStatus();
}

absl::Status Coordinator::PlaceScene() {
  std::shared_ptr<const SceneSource> source;
  uint64_t version;
  std::vector<std::shared_ptr<wire::NodeService::Stub>> stubs;
  std::vector<std::string> addresses;
  uint64_t memory = 0;  // the nodes' together; 0 = one did not say
  bool all_said = true;
  {
    absl::MutexLock lock(&mu_);
    source = scene_;
    version = scene_version_;
    for (const Member& m : members_) {
      stubs.push_back(m.stub);
      addresses.push_back(m.address);
      memory += std::min<uint64_t>(m.memory_bytes, uint64_t{1} << 56);  // no sum overflows
      all_said &= m.memory_bytes > 0;
    }
  }
  const Slot n = options_.nodes;
  const Scene& scene = source->scene();
  const uint64_t elements = source->element_count();
  // A scene the whole cluster cannot keep fails before anything moves;
  // one that fits in sum but not where balancing puts it fails at the slot
  // that cannot hold its share, naming it.
  if (all_said && elements > memory / kKeptBytesPerElement) {
    const uint64_t need = elements * kKeptBytesPerElement;
    return absl::ResourceExhaustedError(absl::StrCat(
        "place: the scene does not fit the cluster: ", elements, " elements need about ", need, " bytes (",
        kKeptBytesPerElement, " per element); its ", n, " nodes have ", memory, " together: ", need - memory,
        " bytes short"));
  }
  capacity_ = options_.capacity > 0 ? options_.capacity : IntervalTree::DefaultCapacity(elements, n);
  wire::NodeConfig config;
  config.set_slot_count(n);
  config.set_capacity(capacity_);
  for (const std::string& a : addresses) config.add_peers(a);
  for (const Material& m : scene.materials) ToWire(m, *config.add_materials());
  for (const Light& l : scene.lights) ToWire(l, *config.add_lights());
  config.set_element_count(static_cast<uint32_t>(elements));
  config.set_scene_version(version);
  // Twice the scene's reach: edits that move geometry a little further
  // out (or the camera) keep the nodes' float margins valid without a
  // placement (Edit places again past it).
  configured_reach_ = 2 * source->ray_reach();
  config.set_ray_reach(configured_reach_);
  {
    std::random_device random;
    do edit_key_ = (uint64_t{random()} << 32) ^ random(); while (edit_key_ == 0);
  }
  config.set_edit_key(edit_key_);
  for (Slot k = 1; k <= n; ++k) {
    config.set_slot(k);
    wire::Empty empty;
    auto ctx = Context(options_.rpc_deadline);
    const grpc::Status st = stubs[k - 1]->Configure(ctx.get(), config, &empty);
    if (!st.ok()) return NodeError(k, "configure", st);
  }
  // Every element enters the root; each node keeps its share and streams
  // the rest to its children, and the root answers once all have settled.
  wire::PlaceReply reply;
  if (n == 1 && options_.place_whole && source->store() != nullptr) {
    auto r = options_.place_whole(source->store());
    if (!r.ok()) return r.status();
    reply = *std::move(r);
  } else {
    // The elements go to the root as they are read (for an upload, parsed
    // again from its files): the coordinator holds a batch, not the scene.
    auto ctx = Context(absl::Minutes(30));
    auto writer = stubs[0]->Place(ctx.get(), &reply);
    ElementBatchWriter batch;
    bool write_failed = false;
    const absl::Status read = source->ForEachElement([&](ElementId id, const Element& e) {
      batch.Add(id, e);
      if (batch.count() >= kElementsPerMessage && !writer->Write(batch.Take())) {
        write_failed = true;
        return absl::UnavailableError("place: the root stopped taking elements");
      }
      return absl::OkStatus();
    });
    if (!read.ok()) {
      // The root must not keep a part of the scene: the stream is cut.
      ctx->TryCancel();
      const grpc::Status st = writer->Finish();
      if (write_failed && !st.ok() && st.error_code() != grpc::StatusCode::CANCELLED)
        return NodeError(1, "place", st);
      return read;
    }
    if (batch.count() > 0) writer->Write(batch.Take());
    writer->WritesDone();
    const grpc::Status st = writer->Finish();
    if (!st.ok()) return NodeError(1, "place", st);
  }
  c_boxes_.assign(n + 1, Box());
  subtree_boxes_.assign(n + 1, Box());
  counts_.assign(n + 1, 0);
  std::vector<char> seen(n + 1, 0);
  for (const wire::SlotSummary& s : reply.slots()) {
    if (s.slot() < 1 || s.slot() > n || seen[s.slot()])
      return absl::InternalError(absl::StrCat("place: bad summary for slot ", s.slot()));
    seen[s.slot()] = 1;
    auto c = FromWire(s.c_box(), "c_box");
    auto sub = FromWire(s.subtree_box(), "subtree_box");
    if (!c.ok()) return c.status();
    if (!sub.ok()) return sub.status();
    c_boxes_[s.slot()] = *c;
    subtree_boxes_[s.slot()] = *sub;
    counts_[s.slot()] = s.elements();
  }
  for (Slot k = 1; k <= n; ++k)
    if (!seen[k]) return absl::InternalError(absl::StrCat("place: ", Where(k), " did not report"));
  absl::MutexLock lock(&mu_);
  for (Slot k = 1; k <= n; ++k)
    if (members_[k - 1].stub == stubs[k - 1]) members_[k - 1].placed_version = version;
  if (options_.log)
    LogF("treeray-coordinator", "placed %zu elements over %u slots (capacity %llu)\n",
                 static_cast<size_t>(elements), n, static_cast<unsigned long long>(capacity_));
  return absl::OkStatus();
}

absl::Status Coordinator::EnsurePlaced(const std::vector<wire::NodeService::Stub*>& stubs, bool need_place) {
  const Slot n = options_.nodes;
  // A node that restarted under the same address holds nothing: ask.
  for (Slot k = 1; k <= n && !need_place; ++k) {
    wire::NodeStatus st;
    auto ctx = Context(options_.rpc_deadline);
    const grpc::Status rpc = stubs[k - 1]->GetStatus(ctx.get(), wire::Empty(), &st);
    if (!rpc.ok()) return NodeError(k, "status", rpc);
    absl::MutexLock lock(&mu_);
    need_place |= st.scene_version() != scene_version_;
  }
  if (need_place) {
    const auto t0 = Clock::now();
    const absl::Status placed = PlaceScene();
    Record("placement", placed, Seconds(t0));
    TR_RETURN_IF_ERROR(placed);
  }
  return absl::OkStatus();
}

Slot Coordinator::CameraSlot(const Vec3& eye) const {
  const Slot n = options_.nodes;
  // The camera's node: the deepest slot whose subtree box holds the eye
  // (the local origin), among subtrees that hold anything.
  std::vector<uint64_t> subtree(n + 2, 0);
  for (Slot k = n; k >= 1; --k)
    subtree[k] = counts_[k] + (2 * k <= n ? subtree[2 * k] : 0) + (2 * k + 1 <= n ? subtree[2 * k + 1] : 0);
  Slot camera_slot = kRootSlot;
  for (;;) {
    Slot next = 0;
    for (Slot c : {LeftSlot(camera_slot), RightSlot(camera_slot)})
      if (c <= n && subtree[c] > 0 && subtree_boxes_[c].Contains(eye)) next = c;
    if (next == 0) break;
    camera_slot = next;
  }

  return camera_slot;
}

absl::Status Coordinator::StartEverywhere(const std::vector<wire::NodeService::Stub*>& stubs,
                                          const wire::FrameSetup& setup, Slot camera_slot) {
  const Slot n = options_.nodes;
  // Every other node at once, then the camera's: all must be ready for its rays.
  std::vector<Slot> others;
  for (Slot k = 1; k <= n; ++k)
    if (k != camera_slot) others.push_back(k);
  for (const std::vector<Slot>& group : {others, std::vector<Slot>{camera_slot}}) {
    std::vector<wire::Empty> empty;
    const std::vector<grpc::Status> st = CallEach(
        group, Contexts(group.size(), options_.rpc_deadline), empty,
        [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
          return stubs[k - 1]->AsyncStartFrame(ctx, setup, cq);
        });
    for (size_t i = 0; i < group.size(); ++i)
      if (!st[i].ok()) return NodeError(group[i], "start frame", st[i]);
  }
  return absl::OkStatus();
}

absl::Status Coordinator::AwaitFrameEnd(const std::vector<wire::NodeService::Stub*>& stubs, uint64_t frame,
                                        Slot camera_slot, uint64_t pixels_total, const FrameRequest& request) {
  const Slot n = options_.nodes;
  // Poll until the camera's node has issued everything and, in two polls
  // running, every packet sent has been handled (counts are monotone, so an
  // unchanged equal total means none was in flight in between).
  int64_t in_flight = 0;
  uint64_t prev_sent = ~0ull, prev_handled = ~0ull;
  std::vector<Slot> all_slots;
  for (Slot k = 1; k <= n; ++k) all_slots.push_back(k);
  // A poll is an RPC to every node: with many slots it comes less often,
  // so that polling stays a small share of the frame's CPU (255 slots
  // polled every 2 ms took more CPU than tracing). The camera's view of
  // the packets in flight is that much older; it counts what it issued
  // since.
  const absl::Duration poll_interval = options_.poll_interval * std::max<int>(1, static_cast<int>(n) / 16);
  for (;;) {
    std::this_thread::sleep_for(absl::ToChronoNanoseconds(poll_interval));
    wire::FrameQuery q;
    q.set_frame(frame);
    q.set_cluster_in_flight(in_flight);
    uint64_t sent = 0, handled = 0, rays = 0, issued = 0;
    bool issuing_done = false;
    absl::Status unreachable, reported;
    std::vector<wire::FrameState> states;
    const std::vector<grpc::Status> rpcs = CallEach(
        all_slots, Contexts(n, options_.rpc_deadline), states,
        [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
          return stubs[k - 1]->AsyncPoll(ctx, q, cq);
        });
    for (Slot k = 1; k <= n; ++k) {
      const wire::FrameState& st = states[k - 1];
      const grpc::Status& rpc = rpcs[k - 1];
      if (!rpc.ok()) {
        unreachable.Update(NodeError(k, "poll", rpc));
        continue;
      }
      if (!st.error().empty()) reported.Update(absl::InternalError(absl::StrCat(Where(k), ": ", st.error())));
      sent += st.sent();
      handled += st.handled();
      rays += st.rays_traced();
      if (k == camera_slot) {
        issuing_done = st.issuing_done();
        issued = st.pixels_issued();
      }
    }
    if (!unreachable.ok()) return unreachable;
    if (!reported.ok()) {
      // A broken stream names its peer's slot; if that node is gone, say so.
      for (Slot k = 1; k <= n; ++k) {
        wire::NodeStatus st;
        auto ctx = Context(absl::Seconds(1));
        const grpc::Status rpc = stubs[k - 1]->GetStatus(ctx.get(), wire::Empty(), &st);
        if (!rpc.ok())
          return absl::UnavailableError(
              absl::StrCat(Where(k), " is unreachable: ", rpc.error_message(), " (", reported.message(), ")"));
      }
      return reported;
    }
    if (request.progress) request.progress(issued, pixels_total, rays);
    if (request.cancelled && request.cancelled())
      return absl::CancelledError("render: the client went away; frame abandoned");
    in_flight = static_cast<int64_t>(sent - std::min(sent, handled));
    if (issuing_done && sent == handled && sent == prev_sent && handled == prev_handled) return absl::OkStatus();
    prev_sent = sent;
    prev_handled = handled;
  }
}

absl::Status Coordinator::CollectFrames(const std::vector<wire::NodeService::Stub*>& stubs, uint64_t frame,
                                        uint64_t pixels_total, Film& film, FrameStats& stats, double* first_pixel) {
  const Slot n = options_.nodes;
  // Each node's pixel sums and counters; the sums add exactly in any order.
  stats.per_slot.resize(n);
  stats.links.resize(static_cast<size_t>(n + 1) * (n + 1));
  for (Slot k = 1; k <= n; ++k) {
    wire::FrameQuery q;
    q.set_frame(frame);
    auto ctx = Context(absl::Minutes(5));
    auto reader = stubs[k - 1]->CollectFrame(ctx.get(), q);
    wire::FrameOutput out;
    absl::Status bad;
    while (reader->Read(&out)) {
      if (out.has_tile()) {
        const wire::FilmTile& t = out.tile();
        const size_t count = static_cast<size_t>(t.hi_size()) / 3;
        if (t.hi_size() != t.lo_size() || t.hi_size() % 3 != 0 || t.first_pixel() + count > pixels_total) {
          bad = absl::InternalError(absl::StrCat(Where(k), ": a film tile outside the image"));
          continue;
        }
        std::vector<ExactSum> sums(count);
        for (size_t i = 0; i < count; ++i)
          for (int c = 0; c < 3; ++c)
            sums[i].AddRaw(c, absl::MakeInt128(t.hi(3 * i + c), t.lo(3 * i + c)));
        film.AddRaw(t.first_pixel(), sums);
      } else if (out.has_stats()) {
        const wire::NodeFrameStats& s = out.stats();
        stats.per_slot[k - 1] = FromWire(s.counters());
        if (s.first_pixel_seconds() >= 0 && (*first_pixel < 0 || s.first_pixel_seconds() < *first_pixel))
          *first_pixel = s.first_pixel_seconds();
        for (const wire::LinkTraffic& l : s.links()) {
          if (l.to() > n) continue;
          stats.links[static_cast<size_t>(k) * (n + 1) + l.to()].Add(FromWire(l));
        }
      }
    }
    const grpc::Status st = reader->Finish();
    if (!st.ok()) return NodeError(k, "collect", st);
    if (!bad.ok()) return bad;
  }
  return absl::OkStatus();
}

Activity Coordinator::activity() const {
  absl::MutexLock lock(&activity_mu_);
  return activity_;
}

void Coordinator::Record(const char* step, const absl::Status& status, double seconds, const FrameResult* frame) {
  absl::MutexLock lock(&activity_mu_);
  Activity::Step& s = std::string(step) == "frame" ? activity_.frames
                      : std::string(step) == "placement" ? activity_.placements
                                                          : activity_.edits;
  ++s.count;
  s.seconds += seconds;
  if (!status.ok()) ++activity_.errors[{step, absl::StatusCodeToString(status.code())}];
  if (frame != nullptr) {
    activity_.trace_seconds += frame->stats.trace_seconds;
    activity_.last = frame->stats;
  }
}

void Coordinator::RecordImage(const Image& image, int pass, int passes) {
  if (!options_.keep_latest_image) return;
  auto copy = std::make_shared<const Image>(image);
  absl::MutexLock lock(&activity_mu_);
  activity_.image = std::move(copy);
  activity_.pass = pass;
  activity_.passes = passes;
  ++activity_.image_version;
}

absl::StatusOr<FrameResult> Coordinator::RenderFrame(const FrameRequest& request) {
  absl::MutexLock frame_lock(&frame_mu_);
  const auto t0 = Clock::now();
  FrameRequest recorded = request;
  recorded.on_pass = [this, &request](const PassImage& p) {
    RecordImage(*p.image, p.pass, p.passes);
    if (request.on_pass) request.on_pass(p);
  };
  recorded.on_tile = [this, &request](const PassImage& p) {
    RecordImage(*p.image, p.pass, p.passes);
    if (request.on_tile) request.on_tile(p);
  };
  auto result = RenderPasses(recorded);
  Record("frame", result.status(), Seconds(t0), result.ok() ? &*result : nullptr);
  if (result.ok() && request.passes == 1 && request.tiles == 1) RecordImage(result->image, 1, 1);
  return result;
}

absl::StatusOr<FrameResult> Coordinator::RenderPasses(const FrameRequest& request) {
  int recoveries = 0;
  if (request.passes == 1 && request.tiles == 1) return RenderSamples(request, FrameSlice{}, &recoveries);
  // Every slice traces the scene loaded now, at the size and spp resolved now.
  FrameRequest fixed = request;
  uint64_t version = 0;
  {
    absl::MutexLock lock(&mu_);
    if (!scene_) return absl::FailedPreconditionError("render: no scene is loaded");
    const Scene& scene = scene_->scene();
    if (fixed.spp <= 0) fixed.spp = scene.render.spp;
    if (fixed.width <= 0) fixed.width = scene.image.width;
    if (fixed.height <= 0) fixed.height = scene.image.height;
    version = scene_version_;
  }
  const int spp = fixed.spp;
  const uint64_t pixels = static_cast<uint64_t>(fixed.width) * static_cast<uint64_t>(fixed.height);
  if (request.passes < 1 || request.passes > spp)
    return absl::InvalidArgumentError(
        absl::StrCat("passes: ", request.passes, " is not between 1 and the frame's ", spp, " samples per pixel"));
  if (request.tiles < 1 || static_cast<uint64_t>(request.tiles) > std::min<uint64_t>(pixels, 65536))
    return absl::InvalidArgumentError(
        absl::StrCat("tiles: ", request.tiles, " is not between 1 and the frame's ", pixels, " pixels (at most 65536)"));
  // Pass k traces samples [spp k / K, spp (k + 1) / K), tile t pixels
  // [P t / T, P (t + 1) / T) (row-major: strips of rows); every (pixel,
  // sample) once, and the sums add exactly, so the last image is the
  // one-pass frame's.
  const auto t0 = Clock::now();
  std::shared_ptr<Film> total;
  FrameResult out;
  const auto sample_at = [&](int k) { return static_cast<int>(int64_t{spp} * k / request.passes); };
  for (int k = 0; k < request.passes; ++k) {
    const int first = sample_at(k), end = sample_at(k + 1);
    for (int t = 0; t < request.tiles; ++t) {
      const uint64_t p0 = pixels * static_cast<uint64_t>(t) / static_cast<uint64_t>(request.tiles);
      const uint64_t p1 = pixels * static_cast<uint64_t>(t + 1) / static_cast<uint64_t>(request.tiles);
      const FrameSlice slice{first, end - first, static_cast<uint32_t>(p0), static_cast<uint32_t>(p1 - p0), version};
      auto part = RenderSamples(fixed, slice, &recoveries);
      if (!part.ok())
        return absl::Status(part.status().code(),
                            absl::StrCat("pass ", k + 1, " of ", request.passes,
                                         request.tiles > 1 ? absl::StrCat(", tile ", t + 1, " of ", request.tiles) : "",
                                         ": ", part.status().message()));
      if (part->sums->pixels() != pixels)
        return absl::InternalError(absl::StrCat("render: a slice came back with ", part->sums->pixels(),
                                                " pixels of the frame's ", pixels));
      if (!total) {
        total = std::make_shared<Film>(part->sums->pixels());
        out.stats = part->stats;
        out.image = Image(part->image.width, part->image.height);
      } else {
        FrameStats& s = out.stats;
        s.setup_seconds += part->stats.setup_seconds;
        s.trace_seconds += part->stats.trace_seconds;
        s.cpu_seconds += part->stats.cpu_seconds;
        s.totals.Add(part->stats.totals);
        for (size_t i = 0; i < s.per_slot.size() && i < part->stats.per_slot.size(); ++i)
          s.per_slot[i].Add(part->stats.per_slot[i]);
        for (size_t i = 0; i < s.links.size() && i < part->stats.links.size(); ++i) s.links[i].Add(part->stats.links[i]);
        for (std::string& e : part->stats.events) s.events.push_back(std::move(e));
      }
      part->sums->ForEachTile([&](uint32_t first_pixel, const ExactSum* sums, uint32_t count) {
        total->AddRaw(first_pixel, std::vector<ExactSum>(sums, sums + count));
      });
      // The tile's pixels now hold `end` samples; the others keep theirs.
      for (uint64_t i = p0; i < p1; ++i)
        out.image.pixels[i] = total->Value(static_cast<uint32_t>(i)) / static_cast<double>(end);
      if (request.tiles > 1 && request.on_tile)
        request.on_tile(PassImage{k + 1, request.passes, end, spp, Seconds(t0), &out.image, t + 1, request.tiles,
                                  static_cast<uint32_t>(p0), static_cast<uint32_t>(p1 - p0)});
    }
    if (request.on_pass) request.on_pass(PassImage{k + 1, request.passes, end, spp, Seconds(t0), &out.image});
  }
  out.stats.counters = out.stats.totals.trace;
  out.stats.spp = spp;
  out.stats.passes = request.passes;
  out.sums = std::move(total);
  return out;
}

absl::StatusOr<FrameResult> Coordinator::RenderSamples(const FrameRequest& request, const FrameSlice& slice,
                                                       int* recoveries_so_far) {
  const absl::Duration wait = request.wait_for_node > absl::ZeroDuration() ? request.wait_for_node
                                                                          : options_.wait_for_node;
  // How far the frame got, for the report of a loss.
  uint64_t issued = 0, total = 0;
  FrameRequest tracked = request;
  tracked.progress = [&](uint64_t i, uint64_t t, uint64_t rays) {
    issued = i;
    total = t;
    if (request.progress) request.progress(i, t, rays);
  };
  std::vector<std::string> events;
  for (int& recoveries = *recoveries_so_far;; ++recoveries) {
    issued = total = 0;
    auto result = TryFrame(tracked, slice);
    if (result.ok()) {
      result->stats.events = std::move(events);
      return result;
    }
    // Bad input, a cancel or a full cluster are not a lost node.
    const absl::StatusCode code = result.status().code();
    if (code != absl::StatusCode::kUnavailable && code != absl::StatusCode::kDeadlineExceeded &&
        code != absl::StatusCode::kInternal && code != absl::StatusCode::kAborted)
      return result.status();
    const std::vector<std::pair<Slot, std::string>> lost = LostSlots();
    if (lost.empty()) return result.status();
    if (recoveries >= options_.max_recoveries)
      return absl::UnavailableError(absl::StrCat("render: gave up after losing ", recoveries,
                                                 " nodes in one frame; last: ", result.status().message()));
    // The frame is re-run whole on the repaired tree: every sample is a
    // function of the scene and the pixel alone, so the image is the one
    // an undisturbed frame makes.
    const std::string at = total > 0 ? absl::StrCat(issued * 100 / total, " %") : "the frame's start";
    const auto t0 = Clock::now();
    std::vector<std::string> how;
    for (const auto& [k, address] : lost) {
      auto replaced = ReplaceNode(k, address, wait);
      if (!replaced.ok())
        return absl::Status(replaced.status().code(),
                            absl::StrCat(replaced.status().message(), " (", result.status().message(), ")"));
      how.push_back(*std::move(replaced));
    }
    // Refilled from the kept scene now, so that the time said is the repair's.
    std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
    std::vector<wire::NodeService::Stub*> stubs;
    {
      absl::MutexLock lock(&mu_);
      for (const Member& m : members_) held.push_back(m.stub);
    }
    for (const auto& h : held) stubs.push_back(h.get());
    absl::Status refilled = CheckMembers();
    if (refilled.ok()) refilled = EnsurePlaced(stubs, true);
    if (!refilled.ok())
      return absl::Status(refilled.code(), absl::StrCat("slot ", lost.front().first, " lost at ", at,
                                                        ": refilling the tree failed: ", refilled.message()));
    const double seconds = Seconds(t0);
    for (size_t i = 0; i < lost.size(); ++i) {
      std::string event =
          absl::StrCat("slot ", lost[i].first, " lost at ", at, ", ", how[i], absl::StrFormat(" in %.1f s", seconds));
      if (options_.log) LogF("treeray-coordinator", "%s\n", event.c_str());
      if (request.event) request.event(event);
      events.push_back(std::move(event));
    }
  }
}

std::vector<std::pair<Slot, std::string>> Coordinator::LostSlots() {
  // Every member at once, briefly: gone is unreachable, or back at its
  // address but holding no scene (it restarted).
  std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
  std::vector<std::string> addresses;
  std::vector<uint64_t> placed;
  {
    absl::MutexLock lock(&mu_);
    for (const Member& m : members_) {
      held.push_back(m.stub);
      addresses.push_back(m.address);
      placed.push_back(m.placed_version);
    }
  }
  std::vector<Slot> all;
  for (Slot k = 1; k <= held.size(); ++k)
    if (held[k - 1]) all.push_back(k);
  std::vector<wire::NodeStatus> states;
  const wire::Empty empty;
  const std::vector<grpc::Status> rpcs = CallEach(
      all, Contexts(all.size(), absl::Seconds(1)), states,
      [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
        return held[k - 1]->AsyncGetStatus(ctx, empty, cq);
      });
  std::vector<std::pair<Slot, std::string>> lost;
  for (size_t i = 0; i < all.size(); ++i) {
    const Slot k = all[i];
    // Back but empty: never configured since it started (a node that was
    // configured for a newer scene and not yet placed is not lost).
    const bool restarted = rpcs[i].ok() && placed[k - 1] != 0 && states[i].scene_version() == 0;
    if (!rpcs[i].ok() || restarted) lost.emplace_back(k, addresses[k - 1]);
  }
  return lost;
}

absl::StatusOr<std::string> Coordinator::ReplaceNode(Slot k, const std::string& lost_address, absl::Duration wait) {
  const absl::Time until = absl::Now() + wait;
  for (;;) {
    std::shared_ptr<wire::NodeService::Stub> own;
    std::string own_address;
    Member spare;
    bool have_spare = false;
    {
      absl::MutexLock lock(&mu_);
      own = members_[k - 1].stub;
      own_address = members_[k - 1].address;
      DropQuietSpares(absl::Now());
      if (!spares_.empty()) {
        spare = std::move(spares_.front());
        spares_.erase(spares_.begin());
        have_spare = true;
      }
    }
    auto alive = [this](wire::NodeService::Stub* stub) {
      wire::NodeStatus st;
      auto ctx = Context(absl::Seconds(1));
      return stub->GetStatus(ctx.get(), wire::Empty(), &st).ok();
    };
    // The slot's own node, back (restarted in place, or registered again
    // for this slot at another address): it is refilled as it is.
    if (own && alive(own.get())) {
      if (have_spare) {
        absl::MutexLock lock(&mu_);
        spares_.insert(spares_.begin(), std::move(spare));
      }
      return own_address == lost_address ? absl::StrCat("its node returned at ", own_address)
                                         : absl::StrCat("its node returned at ", own_address, " (was ", lost_address, ")");
    }
    if (have_spare && alive(spare.stub.get())) {
      absl::MutexLock lock(&mu_);
      Member& m = members_[k - 1];
      if (m.stub != own) {  // the slot registered anew meanwhile: use that, keep the spare
        spares_.insert(spares_.begin(), std::move(spare));
        continue;
      }
      const std::string address = spare.address;
      m = std::move(spare);
      m.placed_version = 0;
      return absl::StrCat("refilled from spare ", address);
    }
    if (absl::Now() >= until)
      return absl::UnavailableError(absl::StrCat("slot ", k, " (", lost_address, ") was lost and no spare or returning node came within ",
                                                 absl::FormatDuration(wait)));
    absl::SleepFor(absl::Milliseconds(100));
  }
}

absl::StatusOr<FrameResult> Coordinator::TryFrame(const FrameRequest& request, const FrameSlice& slice) {
  const auto t0 = Clock::now();
  TR_RETURN_IF_ERROR(CheckMembers());
  const Slot n = options_.nodes;
  std::shared_ptr<const SceneSource> source;
  std::vector<wire::NodeService::Stub*> stubs;
  std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
  bool need_place = false;
  {
    absl::MutexLock lock(&mu_);
    if (slice.scene_version != 0 && scene_version_ != slice.scene_version)
      return absl::FailedPreconditionError(
          "render: the scene was replaced during this progressive or tiled frame; render again");
    source = scene_;
    for (const Member& m : members_) {
      held.push_back(m.stub);
      stubs.push_back(m.stub.get());
      need_place |= m.placed_version != scene_version_;
    }
  }
  TR_RETURN_IF_ERROR(EnsurePlaced(stubs, need_place));

  const Scene& scene = source->scene();
  FrameSettings settings;
  settings.image = scene.image;
  settings.camera = scene.camera;
  settings.render = scene.render;
  settings.mode = request.mode;
  if (request.width > 0) settings.image.width = request.width;
  if (request.height > 0) settings.image.height = request.height;
  if (request.spp > 0) settings.render.spp = request.spp;
  settings.sample_first = slice.sample_first;
  settings.sample_count = slice.sample_count;
  settings.pixel_first = slice.pixel_first;
  settings.pixel_count = slice.pixel_count;
  const Slot camera_slot = CameraSlot(scene.camera.position);

  const uint64_t frame = ++frame_id_;
  wire::FrameSetup setup;
  setup.set_frame(frame);
  ToWire(settings, *setup.mutable_settings());
  setup.set_camera_slot(camera_slot);
  for (Slot k = 1; k <= n; ++k) ToWire(c_boxes_[k], *setup.add_c_boxes());
  setup.set_element_count(static_cast<uint32_t>(source->element_count()));
  auto abort = [&](absl::Status why) {
    wire::FrameQuery q;
    q.set_frame(frame);
    for (Slot k = 1; k <= n; ++k) {
      wire::Empty empty;
      auto ctx = Context(absl::Seconds(1));
      (void)stubs[k - 1]->AbortFrame(ctx.get(), q, &empty);
    }
    return why;
  };
  if (absl::Status st = StartEverywhere(stubs, setup, camera_slot); !st.ok()) return abort(st);
  FrameResult result;
  result.stats.setup_seconds = Seconds(t0);
  const auto t1 = Clock::now();

  const uint64_t pixels_total = static_cast<uint64_t>(settings.image.width) * settings.image.height;
  if (absl::Status st = AwaitFrameEnd(stubs, frame, camera_slot, pixels_total, request); !st.ok()) return abort(st);
  result.stats.trace_seconds = Seconds(t1);

  // Each node's pixel sums and counters; the sums add exactly in any order.
  auto sums = std::make_shared<Film>(static_cast<uint32_t>(pixels_total));
  Film& film = *sums;
  double first_pixel = -1;
  if (absl::Status st = CollectFrames(stubs, frame, pixels_total, film, result.stats, &first_pixel); !st.ok())
    return abort(st);
  result.stats.first_pixel_seconds = result.stats.setup_seconds + std::max(0.0, first_pixel);
  result.stats.nodes = static_cast<int>(n);
  result.stats.camera_slot = camera_slot;
  result.stats.elements = source->element_count();
  result.stats.spp = settings.render.spp;
  for (const SlotCounters& s : result.stats.per_slot) result.stats.totals.Add(s);
  result.stats.counters = result.stats.totals.trace;
  result.stats.cpu_seconds = result.stats.totals.cpu_seconds;
  result.image = Image(settings.image.width, settings.image.height);
  const double samples = settings.end_sample() - settings.first_sample();
  for (uint32_t i = 0; i < pixels_total; ++i) result.image.pixels[i] = film.Value(i) / samples;
  result.sums = std::move(sums);
  return result;
}

wire::ClusterStatus Coordinator::Status() {
  wire::ClusterStatus out;
  std::vector<std::pair<std::string, std::shared_ptr<wire::NodeService::Stub>>> members;
  std::vector<uint64_t> memory;
  std::vector<absl::Duration> quiet;  // since each member's last heartbeat
  {
    absl::MutexLock lock(&mu_);
    out.set_slot_count(static_cast<uint32_t>(members_.size()));
    out.set_scene_loaded(scene_ != nullptr);
    out.set_elements(scene_ ? scene_->element_count() : 0);
    const absl::Time now = absl::Now();
    for (const Member& m : members_) {
      members.emplace_back(m.address, m.stub);
      memory.push_back(m.memory_bytes);
      quiet.push_back(now - m.last_seen);
    }
    for (const Member& m : spares_)
      if (now - m.last_seen < options_.heartbeat_timeout) out.add_spares(m.address);
  }
  uint32_t registered = 0;
  for (size_t i = 0; i < members.size(); ++i) {
    const Slot k = static_cast<Slot>(i + 1);
    wire::SlotHealth& h = *out.add_slots();
    h.set_slot(k);
    h.set_code(PathCode(k));
    h.set_address(members[i].first);
    h.set_memory_bytes(memory[i]);
    if (members[i].first.empty()) {
      h.set_health("missing");
      continue;
    }
    ++registered;
    wire::NodeStatus st;
    auto ctx = Context(absl::Seconds(1));
    const grpc::Status rpc = members[i].second->GetStatus(ctx.get(), wire::Empty(), &st);
    if (!rpc.ok()) {
      h.set_health(absl::StrCat("unreachable: ", rpc.error_message()));
      continue;
    }
    h.set_elements(st.elements());
    h.set_fill(st.capacity() > 0 ? static_cast<double>(st.elements()) / st.capacity() : 0);
    h.set_rays_handled(st.rays_handled());
    h.set_resident_bytes(st.resident_bytes());
    h.set_heap_in_use_bytes(st.heap_in_use_bytes());
    // Answering but not registering: it would not find the coordinator
    // again (a wrong --coordinator after a move, say).
    h.set_health(quiet[i] > options_.heartbeat_timeout
                     ? absl::StrCat("no heartbeat for ", absl::ToInt64Seconds(quiet[i]), " s")
                     : std::string("ok"));
  }
  out.set_registered(registered);
  return out;
}

grpc::Status CoordinatorServiceImpl::Authorize(grpc::ServerContext* ctx, const char* what, bool node_call) const {
  if (node_call && options_.tls) {
    if (ctx->auth_context() && ctx->auth_context()->IsPeerAuthenticated()) return grpc::Status::OK;
    if (options_.token.empty())
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          absl::StrCat("unauthenticated: ", what, ": a node must show a certificate from the "
                                       "cluster's CA (--tls-cert, --tls-key)"));
  }
  if (options_.token.empty()) return grpc::Status::OK;
  const auto& md = ctx->client_metadata();
  const auto it = md.find(kTokenMetadata);
  if (it == md.end())
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        "unauthenticated: no token was sent (--token-file or TREERAY_TOKEN)");
  const std::string_view given(it->second.data(), it->second.size());
  if (given.substr(0, 7) != "Bearer " || !SameToken(given.substr(7), options_.token))
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "unauthenticated: wrong token");
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::Register(grpc::ServerContext* ctx, const wire::RegisterRequest* request,
                                              wire::RegisterReply* reply) {
  if (grpc::Status auth = Authorize(ctx, "register", true); !auth.ok()) return auth;
  auto slot = coordinator_->Register(request->address(), request->slot(), request->memory_bytes());
  if (!slot.ok()) return ToGrpc(slot.status());
  reply->set_slot(*slot);
  reply->set_slot_count(coordinator_->slot_count());
  return grpc::Status::OK;
}

namespace {

// Reads a stream of file chunks as an upload sends them: the chunks of the
// main file (is_scene) go to `main`, every other file into `dir` under a
// name of its own (f0.ply, ...: no sent path can point outside it), with
// `stored` mapping its "file" string to that path. `what` names the call in
// errors; `fingerprint` hashes every path and byte that came.
grpc::Status ReceiveFiles(grpc::ServerReader<wire::FileChunk>* reader, const std::filesystem::path& dir,
                          uint64_t max_bytes, const char* what, const std::function<void(const std::string&)>& main,
                          std::map<std::string, std::string>& stored, bool* have_main, uint64_t* fingerprint) {
  std::string current;
  std::ofstream file;
  wire::FileChunk chunk;
  uint64_t total = 0;
  *fingerprint = 1469598103934665603ull;
  while (reader->Read(&chunk)) {
    *fingerprint = (*fingerprint * 1099511628211ull) ^ std::hash<std::string>()(chunk.path());
    *fingerprint = (*fingerprint * 1099511628211ull) ^ std::hash<std::string>()(chunk.data());
    total += chunk.data().size();
    if (total > max_bytes)
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          absl::StrCat(what, ": more than ", max_bytes, " bytes (the coordinator's --max-upload)"));
    if (chunk.is_scene()) {
      main(chunk.data());
      *have_main = true;
      continue;
    }
    if (chunk.path() != current || !file.is_open()) {
      if (file.is_open()) file.close();
      current = chunk.path();
      auto it = stored.find(current);
      if (it == stored.end()) {
        const std::string ext = std::filesystem::path(current).extension().string();
        it = stored.emplace(current, (dir / absl::StrCat("f", stored.size(), ext)).string()).first;
        file.open(it->second, std::ios::binary);
      } else {
        file.open(it->second, std::ios::binary | std::ios::app);
      }
      if (!file) return grpc::Status(grpc::StatusCode::INTERNAL, absl::StrCat(what, ": cannot store ", current));
    }
    file.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
  }
  return grpc::Status::OK;
}

}  // namespace

grpc::Status CoordinatorServiceImpl::UploadScene(grpc::ServerContext* ctx, grpc::ServerReader<wire::FileChunk>* reader,
                                                 wire::SceneInfo* info) {
  if (grpc::Status auth = Authorize(ctx, "upload", false); !auth.ok()) return auth;
  // Files go to a private folder under their own names (f0.ply, ...), so
  // that no uploaded path can point outside it.
  std::string tmpl = (std::filesystem::temp_directory_path() / "treeray-upload-XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) return grpc::Status(grpc::StatusCode::INTERNAL, "upload: cannot make a folder");
  const std::filesystem::path dir(tmpl);
  // The folder is the scene's once it is loaded (it refills restarted
  // nodes); until then, and for a refused scene, it is removed here.
  struct Cleanup {
    std::filesystem::path d;
    ~Cleanup() {
      std::error_code ec;
      if (!d.empty()) std::filesystem::remove_all(d, ec);
    }
  } cleanup{dir};
  const std::string scene_path = (dir / "scene.json").string();
  std::ofstream scene_file(scene_path, std::ios::binary);
  if (!scene_file) return grpc::Status(grpc::StatusCode::INTERNAL, "upload: cannot store the scene");
  bool have_scene = false;
  std::map<std::string, std::string> stored;  // "file" string -> path here
  uint64_t fingerprint = 0;
  const grpc::Status received = ReceiveFiles(
      reader, dir, options_.max_upload_bytes, "upload",
      [&scene_file](const std::string& data) {
        scene_file.write(data.data(), static_cast<std::streamsize>(data.size()));
      },
      stored, &have_scene, &fingerprint);
  if (!received.ok()) return received;
  if (!have_scene) return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "upload: no scene file was sent");
  // The scene already held, byte for byte: nothing to load or place again.
  if (auto same = coordinator_->SceneWithFingerprint(fingerprint)) {
    *info = *same;
    return grpc::Status::OK;
  }
  scene_file.close();
  if (!scene_file) return grpc::Status(grpc::StatusCode::INTERNAL, "upload: cannot store the scene");
  // Validated as a stream, its elements not kept: the coordinator's memory
  // does not grow with the scene.
  cleanup.d.clear();
  auto scene = SceneSource::FromUpload(dir, scene_path, stored);
  if (!scene.ok()) return ToGrpc(scene.status());
  info->set_elements((*scene)->element_count());
  info->set_degenerate_dropped((*scene)->degenerate_dropped());
  coordinator_->LoadScene(*std::move(scene), fingerprint, *info);
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::Render(grpc::ServerContext* ctx, const wire::RenderRequest* request,
                                            grpc::ServerWriter<wire::RenderUpdate>* writer) {
  if (grpc::Status auth = Authorize(ctx, "render", false); !auth.ok()) return auth;
  // Frames run one at a time; a bounded number wait for their turn.
  struct Admission {
    std::atomic<int>& n;
    ~Admission() { n.fetch_sub(1); }
  } admission{renders_};
  if (renders_.fetch_add(1) >= options_.max_renders)
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        absl::StrCat("render: ", options_.max_renders,
                                     " renders are already running or waiting (the coordinator's --max-renders)"));
  if (!wire::RecursionMode_IsValid(request->mode()))
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "render: unknown mode");
  FrameRequest fr;
  fr.width = static_cast<int>(request->width());
  fr.height = static_cast<int>(request->height());
  fr.spp = static_cast<int>(request->spp());
  fr.mode = request->mode() == wire::MODE_ACCUMULATE ? RecursionMode::kAccumulate : RecursionMode::kReturn;
  fr.cancelled = [ctx] { return ctx->IsCancelled(); };
  fr.wait_for_node = absl::Milliseconds(request->wait_for_node_ms());
  fr.event = [writer](const std::string& event) {
    wire::RenderUpdate u;
    u.set_event(event);
    writer->Write(u);
  };
  const auto start = Clock::now();
  auto last = start - std::chrono::seconds(1);
  fr.progress = [&](uint64_t issued, uint64_t total, uint64_t rays) {
    if (Clock::now() - last < std::chrono::milliseconds(100)) return;
    last = Clock::now();
    wire::RenderUpdate u;
    u.mutable_progress()->set_pixels_issued(issued);
    u.mutable_progress()->set_pixels_total(total);
    u.mutable_progress()->set_rays_traced(rays);
    u.mutable_progress()->set_seconds(Seconds(start));
    writer->Write(u);
  };
  // Pixels [first, end) of an image as ImageTile messages, in order.
  auto send_pixels = [writer](const Image& img, uint32_t from, uint32_t end) {
    for (uint32_t first = from; first < end; first += kPixelsPerImageTile) {
      wire::RenderUpdate u;
      wire::ImageTile& t = *u.mutable_tile();
      t.set_width(static_cast<uint32_t>(img.width));
      t.set_height(static_cast<uint32_t>(img.height));
      t.set_first_pixel(first);
      for (uint32_t i = first; i < std::min(end, first + kPixelsPerImageTile); ++i)
        for (int c = 0; c < 3; ++c) t.add_rgb(img.pixels[i][c]);
      if (!writer->Write(u)) return false;
    }
    return true;
  };
  auto send_image = [&](const Image& img) { return send_pixels(img, 0, static_cast<uint32_t>(img.pixels.size())); };
  auto send_done = [writer](const PassImage& p) {
    wire::RenderUpdate u;
    wire::PassDone& d = *u.mutable_pass();
    d.set_pass(static_cast<uint32_t>(p.pass));
    d.set_passes(static_cast<uint32_t>(p.passes));
    d.set_samples(static_cast<uint32_t>(p.samples));
    d.set_spp(static_cast<uint32_t>(p.spp));
    d.set_seconds(p.seconds);
    d.set_tile(static_cast<uint32_t>(p.tile));
    d.set_tiles(static_cast<uint32_t>(p.tiles));
    d.set_first_pixel(p.first_pixel);
    d.set_pixel_count(p.pixel_count);
    return writer->Write(u);
  };
  fr.passes = request->passes() > 1 ? static_cast<int>(request->passes()) : 1;
  fr.tiles = request->tiles() > 1 ? static_cast<int>(request->tiles()) : 1;
  const bool whole = fr.passes == 1 && fr.tiles == 1;
  bool gone = false;
  if (fr.tiles > 1)
    fr.on_tile = [&](const PassImage& p) {
      gone = gone || !send_pixels(*p.image, p.first_pixel, p.first_pixel + p.pixel_count) || !send_done(p);
    };
  if (!whole)
    fr.on_pass = [&](const PassImage& p) {
      // In tiles, every pixel of the pass went already.
      gone = gone || (fr.tiles == 1 && !send_image(*p.image)) || !send_done(p);
    };
  auto result = coordinator_->RenderFrame(fr);
  if (!result.ok()) return ToGrpc(result.status());
  // A progressive or tiled frame sent the final image already.
  if (gone || (whole && !send_image(result->image)))
    return grpc::Status(grpc::StatusCode::CANCELLED, "render: client went away");
  wire::RenderUpdate u;
  ToWire(result->stats, *u.mutable_summary());
  writer->Write(u);
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::Status(grpc::ServerContext* ctx, const wire::Empty*, wire::ClusterStatus* status) {
  if (grpc::Status auth = Authorize(ctx, "status", false); !auth.ok()) return auth;
  *status = coordinator_->Status();
  return grpc::Status::OK;
}

void ToWire(const FrameStats& s, wire::FrameSummary& out) {
  out.set_setup_seconds(s.setup_seconds);
  out.set_trace_seconds(s.trace_seconds);
  out.set_first_pixel_seconds(s.first_pixel_seconds);
  out.set_nodes(static_cast<uint32_t>(s.nodes));
  out.set_camera_slot(s.camera_slot);
  out.set_elements(s.elements);
  out.set_threads(static_cast<uint32_t>(s.threads));
  out.set_spp(static_cast<uint32_t>(s.spp));
  for (const std::string& e : s.events) out.add_events(e);
  const size_t n1 = s.per_slot.size() + 1;
  for (size_t k = 0; k < s.per_slot.size(); ++k) {
    wire::NodeFrameStats& ns = *out.add_slots();
    ns.set_slot(static_cast<uint32_t>(k + 1));
    ToWire(s.per_slot[k], *ns.mutable_counters());
    for (size_t to = 0; to < n1 && (k + 1) * n1 + to < s.links.size(); ++to) {
      const LinkTraffic& t = s.links[(k + 1) * n1 + to];
      if (!t.Empty()) ToWire(static_cast<Slot>(k + 1), static_cast<Slot>(to), t, *ns.add_links());
    }
  }
}

FrameStats FromWire(const wire::FrameSummary& in) {
  FrameStats s;
  s.setup_seconds = in.setup_seconds();
  s.trace_seconds = in.trace_seconds();
  s.first_pixel_seconds = in.first_pixel_seconds();
  s.nodes = static_cast<int>(in.nodes());
  s.camera_slot = in.camera_slot();
  s.elements = in.elements();
  s.threads = static_cast<int>(in.threads());
  s.spp = static_cast<int>(in.spp());
  s.events.assign(in.events().begin(), in.events().end());
  const size_t n = in.slots_size();
  s.per_slot.resize(n);
  s.links.resize((n + 1) * (n + 1));
  for (size_t k = 0; k < n; ++k) {
    s.per_slot[k] = FromWire(in.slots(k).counters());
    for (const wire::LinkTraffic& l : in.slots(k).links()) {
      if (l.from() > n || l.to() > n) continue;
      s.links[l.from() * (n + 1) + l.to()] = FromWire(l);
    }
  }
  for (const SlotCounters& c : s.per_slot) s.totals.Add(c);
  s.counters = s.totals.trace;
  s.cpu_seconds = s.totals.cpu_seconds;
  return s;
}

}  // namespace treeray

// ------------------------------------------------------------------ edits

namespace treeray {
namespace {

// An edit bigger than this goes as a placement: one message down the
// tree per edit, and past this a whole placement is the cheaper path.
constexpr size_t kMaxEditElements = 200000;

}  // namespace

absl::StatusOr<wire::EditSummary> Coordinator::Edit(const std::string& edits_json,
                                                    std::map<std::string, std::string> files) {
  absl::MutexLock frame_lock(&frame_mu_);  // an edit during a frame waits for it
  const auto t0 = Clock::now();
  auto summary = ApplyEdit(edits_json, std::move(files));
  Record("edit", summary.status(), Seconds(t0));
  return summary;
}

absl::StatusOr<wire::EditSummary> Coordinator::ApplyEdit(const std::string& edits_json,
                                                         std::map<std::string, std::string> files) {
  const auto t0 = Clock::now();
  std::shared_ptr<const SceneSource> source;
  std::shared_ptr<wire::NodeService::Stub> root;
  bool placed = true;
  {
    absl::MutexLock lock(&mu_);
    if (!scene_) return absl::FailedPreconditionError("edit: no scene is loaded");
    source = scene_;
    for (const Member& m : members_) placed &= m.stub != nullptr && m.placed_version == scene_version_;
    root = members_.empty() ? nullptr : members_[0].stub;
  }
  // The edit's mesh files join the scene's folder (they are the scene's now).
  if (!files.empty()) {
    TR_ASSIGN_OR_RETURN(const std::filesystem::path dir, source->WorkDir());
    static std::atomic<uint64_t> serial{0};
    for (auto& [name, path] : files) {
      const std::filesystem::path to =
          dir / absl::StrCat("e", serial.fetch_add(1), std::filesystem::path(name).extension().string());
      std::error_code ec;
      std::filesystem::rename(path, to, ec);
      if (ec) std::filesystem::copy_file(path, to, ec);
      if (ec) return absl::InternalError(absl::StrCat("edit: cannot keep the mesh file ", name, ": ", ec.message()));
      path = to.string();
    }
  }
  TR_ASSIGN_OR_RETURN(SceneEdit change, source->Edit(edits_json, files));
  wire::EditSummary summary;
  summary.set_operations(static_cast<uint32_t>(change.operations));
  summary.set_objects_changed(static_cast<uint32_t>(change.objects_changed));
  summary.set_elements_removed(change.removals.size() + change.moves.size());
  summary.set_elements_inserted(change.inserts.size() + change.moves.size());
  summary.set_elements(change.next->element_count());
  // The edited scene is the loaded one from here; `replace`: its tree is
  // placed again, whole, at the next frame.
  auto commit = [&](bool replace, const std::string& why) {
    absl::MutexLock lock(&mu_);
    scene_ = change.next;
    fingerprint_ = 0;  // the loaded scene is no longer the uploaded bytes
    scene_info_.set_elements(change.next->element_count());
    scene_info_.set_degenerate_dropped(change.next->degenerate_dropped());
    if (replace) {
      ++scene_version_;
      summary.set_replaced(true);
      summary.set_why_replaced(why);
    }
    summary.set_seconds(Seconds(t0));
    if (options_.log)
      LogF("treeray-coordinator", "edit: %d operations, %zu elements out, %zu in%s%s\n",
                   change.operations, change.removals.size(), change.inserts.size(), replace ? "; placed again: " : "",
                   why.c_str());
  };
  // Nodes that hold no tree yet get the edited scene placed at the next frame.
  if (!placed || !root) {
    commit(false, "");
    return summary;
  }
  if (change.next->ray_reach() > configured_reach_) {
    commit(true, "the scene now reaches beyond the float margins the nodes were set up with");
    return summary;
  }
  const size_t changed = change.removals.size() + change.inserts.size() + 2 * change.moves.size();
  if (changed > kMaxEditElements) {
    commit(true, absl::StrCat("the edit changes ", changed, " elements (more than ", kMaxEditElements, ")"));
    return summary;
  }
  const bool touches_tree = changed > 0 || !change.renumber.empty() || change.lights_changed;
  if (touches_tree) {
    wire::EditBatch batch;
    for (const auto& [id, box] : change.removals) {
      wire::ElementRemoval& r = *batch.add_removals();
      r.set_id(id);
      ToWire(box, *r.mutable_box());
    }
    ElementBatchWriter inserts;
    for (const auto& [id, e] : change.inserts) inserts.Add(id, e);
    *batch.mutable_inserts() = inserts.Take();
    ElementBatchWriter moved;
    for (const SceneEdit::Move& m : change.moves) {
      wire::ElementRemoval& r = *batch.add_move_from();
      r.set_id(m.from);
      ToWire(m.box, *r.mutable_box());
      moved.Add(m.to, m.element);
    }
    *batch.mutable_moved() = moved.Take();
    for (const IdRange& r : change.renumber) {
      wire::IdRange& w = *batch.add_renumber();
      w.set_first(r.first);
      w.set_count(r.count);
      w.set_to(r.to);
    }
    batch.set_element_count(static_cast<uint32_t>(change.next->element_count()));
    if (change.lights_changed) {
      batch.set_set_lights(true);
      for (const Light& l : change.next->scene().lights) ToWire(l, *batch.add_lights());
    }
    batch.set_everywhere(!change.renumber.empty() || change.lights_changed);
    batch.set_edit_key(edit_key_);
    wire::EditReply reply;
    auto ctx = Context(absl::Minutes(10));
    const grpc::Status st = root->Edit(ctx.get(), batch, &reply);
    if (!st.ok()) {
      commit(true, "a node failed to apply it");
      const absl::Status err = NodeError(1, "edit", st);
      return absl::Status(err.code(), absl::StrCat(err.message(), " (the edit is kept: the scene is placed again at the next frame)"));
    }
    if (reply.not_found_size() > 0) {
      commit(true, "the tree lacked an element");
      return absl::InternalError(absl::StrCat("edit: no slot holds element ", reply.not_found(0), " (", reply.not_found_size(),
                                              " removals not found; the scene is placed again at the next frame)"));
    }
    const Slot n = options_.nodes;
    for (const wire::SlotSummary& s : reply.slots()) {
      if (s.slot() < 1 || s.slot() > n) continue;
      auto c = FromWire(s.c_box(), "c_box");
      auto sub = FromWire(s.subtree_box(), "subtree_box");
      if (!c.ok() || !sub.ok()) continue;
      c_boxes_[s.slot()] = *c;
      subtree_boxes_[s.slot()] = *sub;
      counts_[s.slot()] = s.elements();
    }
    summary.set_transfers(reply.transfers());
    summary.set_slots_rebuilt(reply.rebuilt());
    summary.set_elements_built(reply.built());
  }
  commit(false, "");
  return summary;
}

absl::Status Coordinator::Place() {
  absl::MutexLock frame_lock(&frame_mu_);
  TR_RETURN_IF_ERROR(CheckMembers());
  std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
  std::vector<wire::NodeService::Stub*> stubs;
  bool need_place = false;
  {
    absl::MutexLock lock(&mu_);
    for (const Member& m : members_) {
      held.push_back(m.stub);
      stubs.push_back(m.stub.get());
      need_place |= m.placed_version != scene_version_;
    }
  }
  return EnsurePlaced(stubs, need_place);
}

absl::StatusOr<std::vector<wire::NodeStatus>> Coordinator::InspectSlots() {
  absl::MutexLock frame_lock(&frame_mu_);
  std::vector<std::shared_ptr<wire::NodeService::Stub>> held;
  {
    absl::MutexLock lock(&mu_);
    for (const Member& m : members_) held.push_back(m.stub);
  }
  std::vector<wire::NodeStatus> out(held.size());
  for (size_t i = 0; i < held.size(); ++i) {
    const Slot k = static_cast<Slot>(i + 1);
    if (!held[i]) return absl::UnavailableError(absl::StrCat("inspect: ", Where(k), " is not registered"));
    auto ctx = Context(absl::Seconds(30));
    const grpc::Status st = held[i]->Inspect(ctx.get(), wire::Empty(), &out[i]);
    if (!st.ok()) return NodeError(k, "inspect", st);
  }
  return out;
}

uint64_t Coordinator::element_count() const {
  absl::MutexLock lock(&mu_);
  return scene_ ? scene_->element_count() : 0;
}

grpc::Status CoordinatorServiceImpl::InspectTree(grpc::ServerContext* ctx, const wire::Empty*,
                                                 wire::TreeInspection* out) {
  if (grpc::Status auth = Authorize(ctx, "inspect", false); !auth.ok()) return auth;
  auto slots = coordinator_->InspectSlots();
  if (!slots.ok()) return ToGrpc(slots.status());
  for (wire::NodeStatus& s : *slots) *out->add_slots() = std::move(s);
  out->set_elements(coordinator_->element_count());
  return grpc::Status::OK;
}

grpc::Status CoordinatorServiceImpl::EditScene(grpc::ServerContext* ctx, grpc::ServerReader<wire::FileChunk>* reader,
                                               wire::EditSummary* summary) {
  if (grpc::Status auth = Authorize(ctx, "edit", false); !auth.ok()) return auth;
  // The edit file in memory (it is small); mesh files to a private
  // folder under their own names, as for an upload.
  std::string tmpl = (std::filesystem::temp_directory_path() / "treeray-edit-XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) return grpc::Status(grpc::StatusCode::INTERNAL, "edit: cannot make a folder");
  struct Cleanup {
    std::filesystem::path d;
    ~Cleanup() {
      std::error_code ec;
      std::filesystem::remove_all(d, ec);
    }
  } cleanup{tmpl};
  std::string edits;
  bool have_edits = false;
  std::map<std::string, std::string> stored;
  uint64_t fingerprint = 0;
  const grpc::Status received = ReceiveFiles(
      reader, cleanup.d, options_.max_upload_bytes, "edit", [&edits](const std::string& data) { edits += data; },
      stored, &have_edits, &fingerprint);
  if (!received.ok()) return received;
  if (!have_edits) return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "edit: no edit file was sent");
  auto result = coordinator_->Edit(edits, std::move(stored));
  if (!result.ok()) return ToGrpc(result.status());
  *summary = *std::move(result);
  return grpc::Status::OK;
}

}  // namespace treeray
