// The ray protocol at one slot, driven directly: what it does with
// packets and values that no correct peer sends.
#include "node/ray_protocol.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/embree_device.h"
#include "node/routing.h"
#include "node/slot_geometry.h"

namespace treeray {
namespace {

// Records what the slot sends and the first failure.
class RecordingOutbox : public Outbox {
 public:
  void SendRay(Slot, Slot, RayPacket) override { ++rays; }
  void SendReturn(Slot, Slot, ReturnPacket) override { ++returns; }
  void AddToPixel(PixelContribution) override { ++pixels; }
  void Fail(absl::Status st) override {
    if (failure.ok()) failure = std::move(st);
  }
  int rays = 0, returns = 0, pixels = 0;
  absl::Status failure;
};

TEST(RayProtocol, AReturnForAWaitNoRayHasFailsTheFrameNamingSlotAndWait) {
  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  const std::vector<Material> materials(1);
  const std::vector<Light> lights;
  const ShadingContext shading{&materials, &lights, RenderSettings{}};
  auto processor = SlotGeometry::Create(*device, std::make_shared<const ElementStore>(), shading);
  ASSERT_TRUE(processor.ok()) << processor.status();
  const RoutingTable routing(std::vector<Box>(4));
  RayProtocol node(2, std::move(processor).value(), &routing, shading, RecursionMode::kReturn);
  RecordingOutbox out;
  SlotCounters c;
  node.HandleReturn(ReturnPacket{{2, 424242}, Vec3(0.5), 17}, out, c);
  EXPECT_EQ(out.failure.code(), absl::StatusCode::kInternal);
  for (const char* part : {"slot 2", "wait id 424242", "pixel 17"})
    EXPECT_TRUE(absl::StrContains(out.failure.message(), part)) << out.failure << " lacks " << part;
  EXPECT_EQ(out.pixels + out.returns + out.rays, 0);  // nothing reached a pixel
}

// Everything a slot sends, each as a text of its exact bits: what the
// packet path and the one-at-a-time path send must be the same multiset.
class LoggingOutbox : public Outbox {
 public:
  void SendRay(Slot, Slot to, RayPacket p) override {
    std::string route;
    for (size_t i = 0; i < p.route.size(); ++i) absl::StrAppend(&route, p.route[i], ",");
    log.push_back(absl::StrCat("ray to ", to, " phase ", static_cast<int>(p.phase), " pixel ",
                               p.ray.pixel, " type ", static_cast<int>(p.ray.type), " path ",
                               p.ray.path, " light ", p.ray.light, ".", p.ray.light_sample, " t ",
                               absl::StrFormat("%a", p.t_best), " best ", p.best, "@", p.best_slot,
                               " route ", route, " ret ", p.ret.slot, " o ", Bits(p.ray.origin),
                               " d ", Bits(p.ray.dir), " w ", Bits(p.ray.weight), " f ",
                               Bits(p.ray.factor), " tmax ", absl::StrFormat("%a", p.ray.tmax)));
  }
  // Wait ids name where a total is awaited, not what it is: left out.
  void SendReturn(Slot, Slot to, ReturnPacket p) override {
    log.push_back(absl::StrCat("return to ", to, " pixel ", p.pixel, " ", Bits(p.value)));
  }
  void AddToPixel(PixelContribution c) override {
    log.push_back(absl::StrCat("pixel ", c.pixel, " ", Bits(c.value)));
  }
  void Fail(absl::Status st) override { log.push_back(absl::StrCat("fail ", st.ToString())); }
  static std::string Bits(const Vec3& v) { return absl::StrFormat("%a %a %a", v.x, v.y, v.z); }
  std::vector<std::string> Sorted() const {
    std::vector<std::string> s = log;
    std::sort(s.begin(), s.end());
    return s;
  }
  std::vector<std::string> log;
};

std::string CountersText(const SlotCounters& c) {
  return absl::StrCat("rays ", c.trace.TotalRays(), " hits ", c.trace.hits, " misses ",
                      c.trace.misses, " blocked ", c.trace.shadow_blocked, " visits ", c.visits,
                      " forwards ", c.forwards, " returns ", c.returns, " private ",
                      c.private_starts, " copy tests ", c.copy_tests);
}

// Rays started a batch at a time (in Embree packets) and one at a time
// leave a slot the same: the same packets to the same peers, the same
// returns and pixel contributions, bit for bit, and the same counters. The
// slot holds mirrored and plain spheres and triangles between two others'
// boxes, in both modes; camera, reflected and shadow rays start here.
TEST(RayProtocol, RaysStartedInPacketsLeaveTheSlotAsRaysOneAtATimeDo) {
  auto device = EmbreeDevice::Create();
  ASSERT_TRUE(device.ok()) << device.status();
  std::vector<Material> materials(2);
  materials[1].reflect = Vec3(0.5);
  std::vector<Light> lights(1);
  lights[0].position = Vec3(0, 5, 0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  auto store = std::make_shared<ElementStore>();
  for (ElementId id = 0; id < 80; ++id) {
    Element e;
    e.material = id % 2;
    if (id % 3 == 0) {
      e.kind = ElementKind::kSphere;
      e.v[0] = Vec3(u(rng), u(rng), u(rng));
      e.radius = 0.05 + 0.1 * std::abs(u(rng));
    } else {
      const Vec3 at(u(rng), u(rng), u(rng));
      for (Vec3& v : e.v) v = at + 0.3 * Vec3(u(rng), u(rng), u(rng));
    }
    store->Add(100 + id, e);  // ids this slot holds; others' are below 100
  }
  // Slot 2 of three: the root's box a plate above, slot 3's beside.
  const std::vector<Box> boxes = {Box(), Box{Vec3(-3, 2, -3), Vec3(3, 2.2, 3)},
                                  Box{Vec3(-1.5), Vec3(1.5)},
                                  Box{Vec3(1, -1, -1), Vec3(2.5, 1, 1)}};
  const RoutingTable routing(boxes);
  RenderSettings settings;
  settings.max_depth = 3;
  const ShadingContext shading{&materials, &lights, settings};
  auto geometry = SlotGeometry::Create(*device, store, shading);
  ASSERT_TRUE(geometry.ok()) << geometry.status();
  std::shared_ptr<const SlotGeometry> shared = std::move(geometry).value();

  std::vector<RayPacket> rays;
  for (uint32_t i = 0; i < 1000; ++i) {
    RayPacket& p = rays.emplace_back();
    p.ray.type =
        i % 3 == 0 ? RayType::kShadow : (i % 3 == 1 ? RayType::kPrimary : RayType::kReflected);
    p.ray.pixel = i;
    p.ray.origin = Vec3(2 * u(rng), 2 * u(rng), 2 * u(rng));
    p.ray.dir = glm::normalize(Vec3(u(rng), u(rng), u(rng)));
    p.ray.tmax = p.ray.type == RayType::kShadow ? 1 + 4 * std::abs(u(rng)) : kInfinity;
    p.ray.weight = Vec3(0.25, 0.5, 0.75);
    p.ray.factor = Vec3(0.5);
  }
  for (const RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn}) {
    SCOPED_TRACE(mode == RecursionMode::kAccumulate ? "accumulate" : "return");
    RayProtocol one(2, shared, &routing, shading, mode), many(2, shared, &routing, shading, mode);
    LoggingOutbox one_out, many_out;
    SlotCounters one_c, many_c;
    for (const RayPacket& p : rays) one.StartRay(p, one_out, one_c);
    std::vector<RayPacket> batch = rays;
    many.StartRays(batch, /*coherent=*/true, many_out, many_c);
    EXPECT_EQ(CountersText(one_c), CountersText(many_c));
    ASSERT_EQ(one_out.log.size(), many_out.log.size());
    EXPECT_EQ(one_out.Sorted(), many_out.Sorted());
    EXPECT_GT(one_c.trace.hits, 20u) << "too few hits here to compare";
    EXPECT_GT(one_c.forwards, 20u) << "too few rays went on to compare";
    EXPECT_EQ(one.waiting(), many.waiting());
  }
}

// An addend is its value times 2^60 truncated towards zero, whichever of
// the two conversions ExactSum takes (64-bit below 2^63, 128-bit above).
TEST(ExactSum, EveryAddendIsItsFixedPointTruncatedTowardsZero) {
  std::vector<double> values = {0.0,
                                -0.0,
                                0x1p-61,
                                -0x1p-61,
                                0.1,
                                -0.1,
                                1.0 / 3,
                                -3.3,
                                7.999999999,
                                std::nextafter(8.0, 0.0),
                                8.0,
                                -8.0,
                                std::nextafter(8.0, 16.0),
                                -std::nextafter(8.0, 16.0),
                                1e5,
                                -1e5,
                                0x1.fffffffffffffp65};
  for (uint64_t i = 0, h = 12345; i < 1000; ++i) {
    h = h * 6364136223846793005ull + 1442695040888963407ull;
    values.push_back(
        std::ldexp(static_cast<double>(h >> 11) * 0x1p-53, static_cast<int>(h % 130) - 64) *
        ((h >> 7) % 2 ? 1 : -1));
  }
  for (double v : values) {
    ExactSum s;
    s.Add(Vec3(v, -v, v));
    const absl::int128 want = static_cast<absl::int128>(v * 0x1p60);
    EXPECT_EQ(s.raw(0), want) << v;
    EXPECT_EQ(s.raw(1), -want) << v;
    EXPECT_EQ(s.raw(2), want) << v;
  }
}

}  // namespace
}  // namespace treeray
