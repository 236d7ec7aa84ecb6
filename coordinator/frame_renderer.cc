#include "coordinator/frame_renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <deque>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/camera.h"
#include "common/exact_sum.h"
#include "common/sampling.h"
#include "common/scene_tree.h"
#include "common/thread_pool.h"
#include "node/wire.h"

namespace treeray {
namespace {

constexpr int kPixelsPerBatch = 64;
// Primaries are issued only while fewer packets than this are queued, so
// memory stays bounded whatever the image size.
constexpr int64_t kMaxQueued = 1 << 16;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// A packet between slots as it crosses the wire: a serialized wire::Ray or
// wire::Return, parsed and validated by the receiving slot.
struct Message {
  bool is_return = false;
  Slot from = 0;
  std::string bytes;
};

// The slots' inboxes: one queue per slot; workers take from any slot.
class Inboxes {
 public:
  explicit Inboxes(Slot n) : queues_(n + 1) {}
  void Push(Slot to, Message m) {
    queued_.fetch_add(1, std::memory_order_relaxed);
    Queue& q = queues_[to];
    absl::MutexLock lock(&q.mu);
    q.items.push_back(std::move(m));
    q.size.store(q.items.size(), std::memory_order_relaxed);
  }
  // Takes everything queued for some slot (a batch, as a node's stream
  // delivers it), starting the scan at `hint`.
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
  // Packets queued or being handled: the frame is done when this is 0 and
  // every primary has been issued.
  std::atomic<int64_t>& queued() { return queued_; }

 private:
  struct Queue {
    absl::Mutex mu;
    std::deque<Message> items ABSL_GUARDED_BY(mu);
    std::atomic<size_t> size{0};  // a hint, read without the lock
  };
  std::vector<Queue> queues_;
  std::atomic<int64_t> queued_{0};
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

// Per-worker traffic figures: packets and bytes per (from, to) link.
struct LinkTraffic {
  uint64_t packets = 0;
  uint64_t bytes = 0;
};

// One worker's view of the transport: packets are serialized to the wire
// format into the inboxes, pixel contributions go to the film (batched, as
// a stream to the collector would).
class LocalOutbox : public Outbox {
 public:
  LocalOutbox(Inboxes& inboxes, Film& film, std::vector<LinkTraffic>& ray_links, std::vector<LinkTraffic>& return_links,
              Slot n)
      : inboxes_(inboxes), film_(film), ray_links_(ray_links), return_links_(return_links), n_(n) {
    pending_.reserve(kBatch);
  }
  ~LocalOutbox() override { Flush(); }
  void SendRay(Slot from, Slot to, RayPacket p) override {
    ray_.Clear();
    ToWire(p, ray_);
    Message m{false, from, ray_.SerializeAsString()};
    Count(ray_links_, from, to, m.bytes.size());
    inboxes_.Push(to, std::move(m));
  }
  void SendReturn(Slot from, Slot to, ReturnPacket p) override {
    ret_.Clear();
    ToWire(p, ret_);
    Message m{true, from, ret_.SerializeAsString()};
    Count(return_links_, from, to, m.bytes.size());
    inboxes_.Push(to, std::move(m));
  }
  void AddToPixel(PixelContribution c) override {
    if (pending_.empty() && !film_.touched()) film_.MarkFirst();
    pending_.push_back(c);
    if (pending_.size() >= kBatch) Flush();
  }
  void Flush() {
    if (pending_.empty()) return;
    film_.AddAll(pending_);
    pending_.clear();
  }

 private:
  void Count(std::vector<LinkTraffic>& links, Slot from, Slot to, size_t bytes) {
    LinkTraffic& l = links[static_cast<size_t>(from) * (n_ + 1) + to];
    ++l.packets;
    l.bytes += bytes;
  }
  static constexpr size_t kBatch = 4096;
  Inboxes& inboxes_;
  Film& film_;
  std::vector<LinkTraffic>& ray_links_;
  std::vector<LinkTraffic>& return_links_;
  const Slot n_;
  wire::Ray ray_;
  wire::Return ret_;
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

absl::StatusOr<RecursionMode> ParseRecursionMode(const std::string& s) {
  if (s == "accumulate") return RecursionMode::kAccumulate;
  if (s == "return") return RecursionMode::kReturn;
  return absl::InvalidArgumentError(absl::StrCat("--mode: '", s, "' is not accumulate or return"));
}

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
  result.stats.setup_seconds = Seconds(t0);
  result.stats.elements = scene.elements.size();
  result.stats.nodes = options.nodes;
  const Slot camera_slot = CameraSlot(tree, Vec3(0));  // the eye is the local origin
  result.stats.camera_slot = camera_slot;
  const int w = scene.image.width, h = scene.image.height;
  const Camera camera(scene.camera, scene.image);
  const RenderSettings& rs = scene.render;
  const int threads = options.threads > 0 ? options.threads : DefaultThreadCount();
  result.stats.threads = threads;

  Inboxes inboxes(n);
  Film film(static_cast<size_t>(w) * h);
  std::vector<std::vector<SlotCounters>> counters(threads, std::vector<SlotCounters>(n + 1));
  const uint64_t pixels_total = static_cast<uint64_t>(w) * h;
  std::atomic<uint64_t> next_pixel{0};
  std::atomic<int> issuing{0};  // workers issuing primaries right now
  std::vector<std::vector<LinkTraffic>> ray_links(threads, std::vector<LinkTraffic>((n + 1) * (n + 1)));
  std::vector<std::vector<LinkTraffic>> return_links(threads, std::vector<LinkTraffic>((n + 1) * (n + 1)));
  const WireLimits limits{n, static_cast<uint32_t>(pixels_total), static_cast<uint32_t>(scene.elements.size()),
                          rs.max_depth};
  std::atomic<uint64_t> rejected{0};
  absl::Mutex error_mu;
  absl::Status first_error;
  const auto t1 = std::chrono::steady_clock::now();

  ParallelFor(threads, threads, [&](int, int worker) {
    LocalOutbox out(inboxes, film, ray_links[worker], return_links[worker], n);
    std::vector<SlotCounters>& c = counters[worker];
    wire::Ray ray_msg;
    wire::Return return_msg;
    std::deque<Message> batch;
    Slot slot = 0;
    for (;;) {
      if (inboxes.PopBatch(static_cast<Slot>(worker), slot, batch)) {
        const int64_t taken = static_cast<int64_t>(batch.size());
        const auto busy_from = std::chrono::steady_clock::now();
        for (Message& m : batch) {
          // What arrives is parsed and validated, never trusted.
          absl::Status st;
          if (!m.is_return) {
            auto p = ray_msg.ParseFromString(m.bytes) ? FromWire(ray_msg, limits)
                                                      : absl::InvalidArgumentError("unparsable ray");
            if (p.ok()) nodes[slot]->HandleRay(*std::move(p), out, c[slot]);
            st = p.status();
          } else {
            auto p = return_msg.ParseFromString(m.bytes) ? FromWire(return_msg, limits)
                                                         : absl::InvalidArgumentError("unparsable return");
            if (p.ok()) nodes[slot]->HandleReturn(*p, out, c[slot]);
            st = p.status();
          }
          if (!st.ok()) {
            rejected.fetch_add(1);
            absl::MutexLock lock(&error_mu);
            if (first_error.ok())
              first_error = absl::InternalError(absl::StrCat("slot ", slot, ": packet from slot ", m.from,
                                                             " rejected: ", st.message()));
          }
        }
        batch.clear();
        c[slot].busy_seconds += Seconds(busy_from);
        inboxes.queued().fetch_sub(taken, std::memory_order_acq_rel);
        continue;
      }
      // Nothing queued: the camera's node issues the next primaries.
      if (inboxes.queued().load() < kMaxQueued && next_pixel.load() < pixels_total) {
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
      if (next_pixel.load() >= pixels_total && issuing.load() == 0 && inboxes.queued().load() == 0) break;
      std::this_thread::yield();
    }
  });
  result.stats.trace_seconds = Seconds(t1);
  result.stats.first_pixel_seconds =
      film.touched() ? std::chrono::duration<double>(film.first() - t0).count() : result.stats.trace_seconds;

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
      result.stats.links[i].ray_packets += ray_links[t][i].packets;
      result.stats.links[i].ray_bytes += ray_links[t][i].bytes;
      result.stats.links[i].return_packets += return_links[t][i].packets;
      result.stats.links[i].return_bytes += return_links[t][i].bytes;
    }
  // A packet a slot rejected means a wrong image: the frame fails.
  if (!first_error.ok()) return first_error;
  return result;
}

}  // namespace treeray
