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

 private:
  absl::Mutex mu_;
  std::vector<ExactSum> sums_;  // written under mu_, read after the frame
};

// One worker's view of the transport: packets go to the inboxes, pixel
// contributions to the film (batched, as a stream to the collector would).
class LocalOutbox : public Outbox {
 public:
  LocalOutbox(Inboxes& inboxes, Film& film) : inboxes_(inboxes), film_(film) { pending_.reserve(kBatch); }
  ~LocalOutbox() override { Flush(); }
  void SendRay(Slot to, RayPacket p) override { inboxes_.Push(to, std::move(p)); }
  void SendReturn(Slot to, ReturnPacket p) override { inboxes_.Push(to, std::move(p)); }
  void AddToPixel(PixelContribution c) override {
    pending_.push_back(c);
    if (pending_.size() >= kBatch) Flush();
  }
  void Flush() {
    if (pending_.empty()) return;
    film_.AddAll(pending_);
    pending_.clear();
  }

 private:
  static constexpr size_t kBatch = 4096;
  Inboxes& inboxes_;
  Film& film_;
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
  const auto t1 = std::chrono::steady_clock::now();

  ParallelFor(threads, threads, [&](int, int worker) {
    LocalOutbox out(inboxes, film);
    std::vector<SlotCounters>& c = counters[worker];
    std::deque<Message> batch;
    Slot slot = 0;
    for (;;) {
      if (inboxes.PopBatch(static_cast<Slot>(worker), slot, batch)) {
        const int64_t taken = static_cast<int64_t>(batch.size());
        for (Message& m : batch) {
          if (auto* ray = std::get_if<RayPacket>(&m)) {
            nodes[slot]->HandleRay(std::move(*ray), out, c[slot]);
          } else {
            nodes[slot]->HandleReturn(std::get<ReturnPacket>(m), out, c[slot]);
          }
        }
        batch.clear();
        inboxes.queued().fetch_sub(taken, std::memory_order_acq_rel);
        continue;
      }
      // Nothing queued: the camera's node issues the next primaries.
      if (inboxes.queued().load() < kMaxQueued && next_pixel.load() < pixels_total) {
        issuing.fetch_add(1);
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
        issuing.fetch_sub(1);
        if (options.progress && first < pixels_total) options.progress(std::min(last, pixels_total), pixels_total);
        continue;
      }
      if (next_pixel.load() >= pixels_total && issuing.load() == 0 && inboxes.queued().load() == 0) break;
      std::this_thread::yield();
    }
  });
  result.stats.trace_seconds = Seconds(t1);

  result.image = Image(w, h);
  for (size_t i = 0; i < result.image.pixels.size(); ++i)
    result.image.pixels[i] = film.Value(i) / static_cast<double>(rs.spp);
  result.stats.per_slot.resize(n);
  for (int t = 0; t < threads; ++t)
    for (Slot k = 1; k <= n; ++k) result.stats.per_slot[k - 1].Add(counters[t][k]);
  for (const SlotCounters& s : result.stats.per_slot) result.stats.totals.Add(s);
  result.stats.counters = result.stats.totals.trace;
  return result;
}

}  // namespace treeray
