#include "coordinator/frame_renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <thread>
#include <variant>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/camera.h"
#include "common/exact_sum.h"
#include "common/sampling.h"
#include "common/scene_tree.h"
#include "common/thread_pool.h"
#include "node/peer_links.h"

namespace treeray {
namespace {

constexpr int kPixelsPerBatch = 64;
// Primaries are issued only while fewer packets than this are queued, so
// memory stays bounded whatever the image size.
constexpr int64_t kMaxQueued = 1 << 16;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

using Message = std::variant<RayPacket, ReturnPacket>;

// The slots' inboxes: one queue per slot, filled by the slots' gRPC
// services; workers take from any slot.
class Inboxes {
 public:
  explicit Inboxes(Slot n) : queues_(n + 1) {}
  void Push(Slot to, std::vector<RayPacket> rays, std::vector<ReturnPacket> returns) {
    Queue& q = queues_[to];
    absl::MutexLock lock(&q.mu);
    for (RayPacket& r : rays) q.items.push_back(std::move(r));
    for (ReturnPacket& r : returns) q.items.push_back(r);
    q.size.store(q.items.size(), std::memory_order_relaxed);
  }
  // Takes everything queued for some slot, starting the scan at `hint`.
  bool PopBatch(Slot hint, Slot& slot, std::deque<Message>& batch) {
    const Slot n = static_cast<Slot>(queues_.size() - 1);
    for (Slot i = 0; i < n; ++i) {
      const Slot k = 1 + (hint + i) % n;
      Queue& q = queues_[k];
      if (q.size.load(std::memory_order_relaxed) == 0) continue;
      absl::MutexLock lock(&q.mu);
      if (q.items.empty()) continue;
      batch.swap(q.items);
      q.size.store(0, std::memory_order_relaxed);
      slot = k;
      return true;
    }
    return false;
  }

 private:
  struct Queue {
    absl::Mutex mu;
    std::deque<Message> items ABSL_GUARDED_BY(mu);
    std::atomic<size_t> size{0};  // a hint, read without the lock
  };
  std::vector<Queue> queues_;
};

// The frame's pixels as order-independent sums, shared by all workers,
// which hand in their contributions in batches.
class Film {
 public:
  explicit Film(size_t pixels) : sums_(pixels) {}
  void AddAll(const std::vector<PixelContribution>& batch) {
    absl::MutexLock lock(&mu_);
    for (const PixelContribution& c : batch) sums_[c.pixel].Add(c.value);
  }
  Vec3 Value(size_t pixel) const { return sums_[pixel].Value(); }
  // When the first contribution of the frame was made.
  bool touched() const { return touched_.load(std::memory_order_relaxed); }
  void MarkFirst() {
    if (!touched_.exchange(true)) first_ = std::chrono::steady_clock::now();
  }
  std::chrono::steady_clock::time_point first() const { return first_; }

 private:
  std::atomic<bool> touched_{false};
  std::chrono::steady_clock::time_point first_;
  absl::Mutex mu_;
  std::vector<ExactSum> sums_;  // written under mu_, read after the frame
};

// One worker's view of the transport: packets for other slots go out over
// its gRPC streams (batched per link), contributions to the film.
// `in_flight` counts packets sent and not yet handled: the frame is done
// when it is 0 and every primary has been issued.
class WorkerOutbox : public Outbox {
 public:
  WorkerOutbox(PeerLinks& links, Film& film, std::atomic<int64_t>& in_flight)
      : links_(links), film_(film), in_flight_(in_flight) {
    pending_.reserve(kBatch);
  }
  ~WorkerOutbox() override { FlushPixels(); }
  void SendRay(Slot from, Slot to, RayPacket p) override {
    in_flight_.fetch_add(1, std::memory_order_relaxed);
    links_.Add(from, to, p);
  }
  void SendReturn(Slot from, Slot to, ReturnPacket p) override {
    in_flight_.fetch_add(1, std::memory_order_relaxed);
    links_.Add(from, to, p);
  }
  void AddToPixel(PixelContribution c) override {
    if (pending_.empty() && !film_.touched()) film_.MarkFirst();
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
  PeerLinks& links_;
  Film& film_;
  std::atomic<int64_t>& in_flight_;
  std::vector<PixelContribution> pending_;
};

// The camera sits in the deepest slot whose subtree box contains the eye.
Slot CameraSlot(const IntervalTree& tree, const Vec3& eye) {
  Slot k = kRootSlot;
  for (;;) {
    Slot next = 0;
    for (Slot c : {LeftSlot(k), RightSlot(k)})
      if (c <= tree.slot_count() && tree.slot(c).SubtreeCount() > 0 && tree.slot(c).SubtreeBox().Contains(eye))
        next = c;
    if (next == 0) return k;
    k = next;
  }
}

}  // namespace

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (options.nodes < 1) return absl::InvalidArgumentError("--nodes: must be >= 1");
  // Geometry far from the world origin keeps its precision relative to
  // the camera: every position becomes camera-relative, in double.
  Recenter(scene, scene.camera.position);
  const Slot n = static_cast<Slot>(options.nodes);
  SceneTree placement(scene, n, options.capacity);
  const IntervalTree& tree = placement.tree();
  std::vector<Box> c_boxes(n + 1);
  for (Slot k = 1; k <= n; ++k) c_boxes[k] = tree.slot(k).size() ? tree.slot(k).CBox() : Box();
  const RoutingTable routing(std::move(c_boxes));

  auto device = EmbreeDevice::Create();
  if (!device.ok()) return device.status();
  const ShadingContext shading{&scene.materials, &scene.lights, scene.render};
  std::vector<std::unique_ptr<SlotNode>> nodes(n + 1);
  for (Slot k = 1; k <= n; ++k) {
    std::vector<ElementId> ids;
    ids.reserve(tree.slot(k).size());
    for (const auto& [id, box] : tree.slot(k).elements()) ids.push_back(id);
    std::sort(ids.begin(), ids.end());
    auto proc = Processor::Create(*device, scene.elements, std::move(ids), shading);
    if (!proc.ok()) return absl::Status(proc.status().code(), absl::StrCat("slot ", k, ": ", proc.status().message()));
    nodes[k] = std::make_unique<SlotNode>(k, *std::move(proc), &routing, shading, options.mode);
  }

  FrameResult result;
  result.stats.elements = scene.elements.size();
  result.stats.nodes = options.nodes;
  const Slot camera_slot = CameraSlot(tree, Vec3(0));  // the eye is the local origin
  result.stats.camera_slot = camera_slot;
  const int w = scene.image.width, h = scene.image.height;
  const Camera camera(scene.camera, scene.image);
  const RenderSettings& rs = scene.render;
  const int threads = options.threads > 0 ? options.threads : DefaultThreadCount();
  result.stats.threads = threads;
  const uint64_t pixels_total = static_cast<uint64_t>(w) * h;

  // Each slot serves its NodeService on an in-process channel: the same
  // streams, batches and validation as daemons over TCP.
  Inboxes inboxes(n);
  std::atomic<int64_t> in_flight{0};
  absl::Mutex error_mu;
  absl::Status first_error;
  const WireLimits limits{n, static_cast<uint32_t>(pixels_total), static_cast<uint32_t>(scene.elements.size()),
                          rs.max_depth};
  std::vector<std::unique_ptr<NodeServiceImpl>> services(n + 1);
  std::vector<std::unique_ptr<grpc::Server>> servers(n + 1);
  std::vector<std::unique_ptr<wire::NodeService::Stub>> stubs(n + 1);
  if (n > 1) {
    for (Slot k = 1; k <= n; ++k) {
      services[k] = std::make_unique<NodeServiceImpl>(
          k, limits,
          [&inboxes](Slot self, std::vector<RayPacket> rays, std::vector<ReturnPacket> returns) {
            inboxes.Push(self, std::move(rays), std::move(returns));
          },
          [&](size_t packets, const absl::Status& why) {
            in_flight.fetch_sub(static_cast<int64_t>(packets));
            absl::MutexLock lock(&error_mu);
            first_error.Update(absl::InternalError(absl::StrCat("packets rejected: ", why.message())));
          });
      grpc::ServerBuilder builder;
      builder.RegisterService(services[k].get());
      servers[k] = builder.BuildAndStart();
      if (!servers[k]) return absl::InternalError(absl::StrCat("slot ", k, ": cannot start its in-process server"));
      stubs[k] = wire::NodeService::NewStub(servers[k]->InProcessChannel(grpc::ChannelArguments()));
    }
  }
  result.stats.setup_seconds = Seconds(t0);

  Film film(static_cast<size_t>(w) * h);
  std::vector<std::vector<SlotCounters>> counters(threads, std::vector<SlotCounters>(n + 1));
  std::vector<std::vector<LinkTraffic>> traffic(threads, std::vector<LinkTraffic>((n + 1) * (n + 1)));
  std::atomic<uint64_t> next_pixel{0};
  std::atomic<int> issuing{0};  // workers issuing primaries right now
  const auto t1 = std::chrono::steady_clock::now();

  ParallelFor(threads, threads, [&](int, int worker) {
    PeerLinks links(n, [&stubs](Slot k) { return stubs[k].get(); }, &traffic[worker]);
    WorkerOutbox out(links, film, in_flight);
    std::vector<SlotCounters>& c = counters[worker];
    std::deque<Message> batch;
    Slot slot = 0;
    auto fail = [&](const absl::Status& st) {
      absl::MutexLock lock(&error_mu);
      first_error.Update(st);
    };
    for (;;) {
      if (inboxes.PopBatch(static_cast<Slot>(worker), slot, batch)) {
        const int64_t taken = static_cast<int64_t>(batch.size());
        const auto busy_from = std::chrono::steady_clock::now();
        for (Message& m : batch) {
          if (auto* ray = std::get_if<RayPacket>(&m)) {
            nodes[slot]->HandleRay(std::move(*ray), out, c[slot]);
          } else {
            nodes[slot]->HandleReturn(std::get<ReturnPacket>(m), out, c[slot]);
          }
        }
        batch.clear();
        c[slot].busy_seconds += Seconds(busy_from);
        in_flight.fetch_sub(taken, std::memory_order_acq_rel);
        continue;
      }
      // Nothing to do here: what this worker batched must go out first.
      if (absl::Status st = links.FlushAll(); !st.ok()) {
        fail(st);
        break;
      }
      // The camera's node issues the next primaries.
      if (in_flight.load() < kMaxQueued && next_pixel.load() < pixels_total) {
        issuing.fetch_add(1);
        const auto busy_from = std::chrono::steady_clock::now();
        const uint64_t first = next_pixel.fetch_add(kPixelsPerBatch);
        const uint64_t last = std::min<uint64_t>(pixels_total, first + kPixelsPerBatch);
        for (uint64_t pixel = first; pixel < last; ++pixel) {
          const int x = static_cast<int>(pixel % w), y = static_cast<int>(pixel / w);
          for (int s = 0; s < rs.spp; ++s) {
            const glm::dvec2 off = PixelSampleOffset(rs.seed, static_cast<uint32_t>(pixel), s, rs.spp);
            RayPacket p;
            p.ray.type = RayType::kPrimary;
            p.ray.pixel = static_cast<uint32_t>(pixel);
            p.ray.sample = static_cast<uint32_t>(s);
            p.ray.origin = camera.position();
            p.ray.dir = camera.Direction(x + off.x, y + off.y);
            nodes[camera_slot]->StartRay(std::move(p), out, c[camera_slot]);
          }
        }
        c[camera_slot].busy_seconds += Seconds(busy_from);
        issuing.fetch_sub(1);
        if (options.progress && first < pixels_total) options.progress(std::min(last, pixels_total), pixels_total);
        continue;
      }
      if (next_pixel.load() >= pixels_total && issuing.load() == 0 && in_flight.load() == 0) break;
      {
        absl::MutexLock lock(&error_mu);
        if (!first_error.ok()) break;
      }
      std::this_thread::yield();
    }
    out.FlushPixels();
    if (absl::Status st = links.Close(); !st.ok()) fail(st);
  });
  result.stats.trace_seconds = Seconds(t1);
  result.stats.first_pixel_seconds =
      film.touched() ? std::chrono::duration<double>(film.first() - t0).count() : result.stats.trace_seconds;
  for (Slot k = 1; k <= n; ++k)
    if (servers[k]) servers[k]->Shutdown();
  // A packet a slot rejected, or a broken stream, means a wrong image.
  if (!first_error.ok()) return first_error;

  result.image = Image(w, h);
  for (size_t i = 0; i < result.image.pixels.size(); ++i)
    result.image.pixels[i] = film.Value(i) / static_cast<double>(rs.spp);
  result.stats.per_slot.resize(n);
  for (int t = 0; t < threads; ++t)
    for (Slot k = 1; k <= n; ++k) result.stats.per_slot[k - 1].Add(counters[t][k]);
  for (const SlotCounters& s : result.stats.per_slot) result.stats.totals.Add(s);
  result.stats.counters = result.stats.totals.trace;
  result.stats.links.resize(static_cast<size_t>(n + 1) * (n + 1));
  for (int t = 0; t < threads; ++t)
    for (size_t i = 0; i < result.stats.links.size(); ++i) {
      result.stats.links[i].ray_packets += traffic[t][i].ray_packets;
      result.stats.links[i].ray_bytes += traffic[t][i].ray_bytes;
      result.stats.links[i].return_packets += traffic[t][i].return_packets;
      result.stats.links[i].return_bytes += traffic[t][i].return_bytes;
    }
  return result;
}

}  // namespace treeray
