// The ray protocol's receiving edge on arbitrary bytes: a RayBatch parsed
// and decoded with the frame's limits (DecodeBatch, what a node runs on
// every batch from a peer), in the mode the first byte picks. What it
// accepts must keep the limits it was given.
// TREERAY_FUZZ_SEEDS=DIR writes a seed corpus (batches BatchWriter makes)
// and exits.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "cluster/ray_wire.h"
#include "common/camera.h"
#include "proto/treeray.pb.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

using namespace treeray;

constexpr uint32_t kPixels = 64;
constexpr uint32_t kElements = 100;
constexpr Slot kSlots = 7;

const Camera& TheCamera() {
  static const Camera camera(CameraSpec{}, ImageSize{8, 8});
  return camera;
}
const std::vector<Light>& TheLights() {
  static const std::vector<Light> lights = [] {
    Light point, quad;
    quad.type = Light::Type::kQuad;
    quad.edge1 = Vec3(1, 0, 0);
    quad.edge2 = Vec3(0, 0, 1);
    quad.samples = 4;
    return std::vector<Light>{point, quad};
  }();
  return lights;
}
WireLimits Limits(RecursionMode mode) {
  WireLimits l;
  l.slot_count = kSlots;
  l.pixel_count = kPixels;
  l.element_count = kElements;
  l.max_depth = 5;
  l.mode = mode;
  l.camera = &TheCamera();
  l.width = 8;
  l.spp = 2;
  l.lights = &TheLights();
  return l;
}

void WriteSeeds(const char* dir) {
  int n = 0;
  for (RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn}) {
    BatchWriter w(2, 1, mode);
    for (int type = 0; type < 4; ++type) {
      RayPacket p;
      p.ray.type = static_cast<RayType>(type);
      p.ray.pixel = 9;
      p.ray.sample = 1;
      p.ray.depth = type == 0 ? 0 : 1;
      p.ray.origin = Vec3(0.5, -1, 2);
      p.ray.dir = glm::normalize(Vec3(1, 2, 3));
      p.ray.weight = Vec3(0.25f);
      p.ray.factor = Vec3(0.5f);
      p.ray.light = type == 1 ? 1 : 0;
      p.ray.light_sample = 3;
      p.route = {3, 1};
      if (type == 2) {
        p.best = 7;
        p.t_best = 1.5;
        p.best_slot = 3;
      }
      p.ret = {2, 11};
      w.Add(p);
    }
    if (mode == RecursionMode::kReturn) w.Add(ReturnPacket{{1, 5}, Vec3(0.125f), 12});
    fuzz::WriteSeed(dir, n++, static_cast<char>(mode == RecursionMode::kReturn),
                    w.Take().SerializeAsString());
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) { return fuzz::SeedsOnRequest(WriteSeeds); }

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const RecursionMode mode = (data[0] & 1) ? RecursionMode::kReturn : RecursionMode::kAccumulate;
  wire::RayBatch batch;
  if (!batch.ParseFromArray(data + 1, static_cast<int>(size - 1))) return 0;
  auto decoded = DecodeBatch(batch, 1, Limits(mode));
  if (!decoded.ok()) return 0;
  for (const RayPacket& p : decoded->rays) {
    const bool finite = std::isfinite(p.ray.origin.x) && std::isfinite(p.ray.dir.x) &&
                        std::isfinite(p.ray.weight.x);
    if (p.ray.pixel >= kPixels || !finite || (p.best != kNoElement && p.best >= kElements) ||
        p.best_slot > kSlots)
      __builtin_trap();
    for (size_t i = 0; i < p.route.size(); ++i)
      if (p.route[i] == 0 || p.route[i] > kSlots) __builtin_trap();
  }
  for (const ReturnPacket& r : decoded->returns)
    if (r.pixel >= kPixels || r.to.slot > kSlots) __builtin_trap();
  return 0;
}
