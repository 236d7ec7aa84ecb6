// The ray protocol at one slot and its pixel sums, driven directly: what
// they do with packets and values that no correct peer sends.
#include "node/ray_protocol.h"

#include <gtest/gtest.h>

#include <cmath>

#include "absl/strings/match.h"
#include "cluster/film.h"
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

// Pixel sums hold finite values below 2^66 exactly; anything else fails
// the frame, naming the pixel, instead of converting with undefined
// behaviour or vanishing from the sum.
TEST(Film, ContributionsPixelSumsCannotHoldAreErrorsNamingThePixel) {
  for (const Vec3& bad :
       {Vec3(std::nan(""), 0, 0), Vec3(0, INFINITY, 0), Vec3(0, 0, -0x1p66), Vec3(1e30)}) {
    EXPECT_FALSE(ExactSum::Summable(bad));
    ExactSum s;
    s.Add(Vec3(1));
    s.Add(bad);
    EXPECT_TRUE(std::isnan(s.Value().x)) << "an invalid sum must not look valid";
    ExactSum t;
    t.Add(s);
    EXPECT_TRUE(std::isnan(t.Value().y)) << "invalid travels through sums of sums";
  }
  EXPECT_TRUE(ExactSum::Summable(Vec3(0x1p65, -0x1p65, 0)));
  Film film(64);
  const absl::Status st = film.AddAll({{3, Vec3(0.25)}, {5, Vec3(INFINITY, 0, 0)}, {7, Vec3(0.5)}});
  EXPECT_EQ(st.code(), absl::StatusCode::kOutOfRange);
  EXPECT_TRUE(absl::StrContains(st.message(), "pixel 5")) << st;
  EXPECT_EQ(film.Value(3), Vec3(0.25));
  EXPECT_EQ(film.Value(5), Vec3(0));
  EXPECT_EQ(film.Value(7), Vec3(0.5));
}

}  // namespace
}  // namespace treeray
