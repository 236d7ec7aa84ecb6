#include "coordinator/frame_renderer.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <numeric>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/camera.h"
#include "common/sampling.h"
#include "common/thread_pool.h"

namespace treeray {
namespace {

constexpr int kTileSize = 16;
constexpr size_t kMaxLevels = 66;  // max_depth (64) + primary + shadow

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Traces one pixel sample to completion on `processor`. Both modes visit
// rays depth-first in spawn order, so sums are taken in a fixed order.
class SampleTracer {
 public:
  SampleTracer(const Processor& processor, TraceCounters& counters)
      : processor_(processor), counters_(counters), steps_(kMaxLevels) {}

  Vec3 Accumulate(const RayWork& primary) {
    Vec3 sum(0);
    stack_.clear();
    stack_.push_back(primary);
    while (!stack_.empty()) {
      RayWork ray = stack_.back();
      stack_.pop_back();
      processor_.Trace(ray, step_, counters_);
      if (ray.type == RayType::kShadow) {
        if (step_.radiance != Vec3(0)) sum += ray.weight;
        continue;
      }
      sum += ray.weight * step_.radiance;
      for (auto it = step_.spawned.rbegin(); it != step_.spawned.rend(); ++it) stack_.push_back(*it);
    }
    return sum;
  }

  // The paper's recursion: a ray waits for its secondary rays' totals.
  Vec3 Return(const RayWork& ray, size_t level = 0) {
    // steps_ never grows: max_depth <= 64, so references stay valid.
    TraceStep& step = steps_[level];
    processor_.Trace(ray, step, counters_);
    Vec3 total = step.radiance;
    for (size_t i = 0; i < step.spawned.size(); ++i) {
      const RayWork child = steps_[level].spawned[i];
      if (child.type == RayType::kShadow) {
        TraceStep& s = ShadowStep();
        processor_.Trace(child, s, counters_);
        total += s.radiance;
      } else {
        total += child.factor * Return(child, level + 1);
      }
    }
    return total;
  }

 private:
  TraceStep& ShadowStep() { return shadow_step_; }

  const Processor& processor_;
  TraceCounters& counters_;
  std::vector<RayWork> stack_;
  TraceStep step_;
  TraceStep shadow_step_;
  std::vector<TraceStep> steps_;
};

}  // namespace

const char* RecursionModeName(RecursionMode m) {
  return m == RecursionMode::kAccumulate ? "accumulate" : "return";
}

absl::StatusOr<RecursionMode> ParseRecursionMode(const std::string& s) {
  if (s == "accumulate") return RecursionMode::kAccumulate;
  if (s == "return") return RecursionMode::kReturn;
  return absl::InvalidArgumentError(absl::StrCat("--mode: '", s, "' is not accumulate or return"));
}

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  // Geometry far from the world origin keeps its precision relative to
  // the camera: every position becomes camera-relative, in double.
  Recenter(scene, scene.camera.position);
  auto device = EmbreeDevice::Create();
  if (!device.ok()) return device.status();
  std::vector<ElementId> ids(scene.elements.size());
  std::iota(ids.begin(), ids.end(), 0);
  ShadingContext shading{&scene.materials, &scene.lights, scene.render};
  auto processor = Processor::Create(*device, scene.elements, std::move(ids), shading);
  if (!processor.ok()) return processor.status();

  FrameResult result;
  result.stats.setup_seconds = Seconds(t0);
  result.stats.elements = scene.elements.size();
  const int w = scene.image.width, h = scene.image.height;
  result.image = Image(w, h);
  const Camera camera(scene.camera, scene.image);
  const RenderSettings& rs = scene.render;

  const int tiles_x = (w + kTileSize - 1) / kTileSize;
  const int tiles_y = (h + kTileSize - 1) / kTileSize;
  const int threads = std::min(options.threads > 0 ? options.threads : DefaultThreadCount(),
                               tiles_x * tiles_y);
  result.stats.threads = threads;
  std::vector<TraceCounters> counters(threads);
  std::atomic<uint64_t> pixels_done{0};
  const uint64_t pixels_total = static_cast<uint64_t>(w) * h;
  const auto t1 = std::chrono::steady_clock::now();

  ParallelFor(tiles_x * tiles_y, threads, [&](int tile, int worker) {
    SampleTracer tracer(**processor, counters[worker]);
    const int tx = tile % tiles_x, ty = tile / tiles_x;
    const int x_end = std::min(w, (tx + 1) * kTileSize), y_end = std::min(h, (ty + 1) * kTileSize);
    for (int y = ty * kTileSize; y < y_end; ++y) {
      for (int x = tx * kTileSize; x < x_end; ++x) {
        const uint32_t pixel = static_cast<uint32_t>(y) * w + x;
        Vec3 sum(0);
        for (int s = 0; s < rs.spp; ++s) {
          const glm::dvec2 off = PixelSampleOffset(rs.seed, pixel, s, rs.spp);
          RayWork ray;
          ray.type = RayType::kPrimary;
          ray.pixel = pixel;
          ray.sample = static_cast<uint32_t>(s);
          ray.origin = camera.position();
          ray.dir = camera.Direction(x + off.x, y + off.y);
          sum += options.mode == RecursionMode::kAccumulate ? tracer.Accumulate(ray) : tracer.Return(ray);
        }
        result.image.at(x, y) = sum / static_cast<double>(rs.spp);
      }
    }
    const uint64_t done = pixels_done.fetch_add((x_end - tx * kTileSize) * (y_end - ty * kTileSize)) +
                          (x_end - tx * kTileSize) * (y_end - ty * kTileSize);
    if (options.progress) options.progress(done, pixels_total);
  });
  result.stats.trace_seconds = Seconds(t1);
  for (const TraceCounters& c : counters) result.stats.counters.Add(c);
  return result;
}

}  // namespace treeray
