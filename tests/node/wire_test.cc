#include "node/wire.h"

#include <gtest/gtest.h>

#include <cmath>

namespace treeray {
namespace {

RayPacket Sample() {
  RayPacket p;
  p.ray.type = RayType::kReflected;
  p.ray.depth = 2;
  p.ray.pixel = 17;
  p.ray.sample = 3;
  p.ray.path = 14;
  p.ray.skip = 5;
  p.ray.inward = true;
  p.ray.origin = Vec3(1e5 + 0.125, -3, 1e-9);
  p.ray.dir = glm::normalize(Vec3(1, 2, -3));
  p.ray.tmin = 0;
  p.ray.tmax = 7.5;
  p.ray.weight = Vec3(0.5, 0.25, 0.125);
  p.ray.factor = Vec3(0.9, 0.8, 0.7);
  p.t_best = 3.25;
  p.best = 41;
  p.best_slot = 3;
  p.ret = {2, 99};
  return p;
}

const WireLimits kLimits{7, 100, 50, 5};

TEST(Wire, RayRoundTripIsExact) {
  wire::Ray m;
  ToWire(Sample(), m);
  wire::Ray parsed;
  ASSERT_TRUE(parsed.ParseFromString(m.SerializeAsString()));
  auto p = FromWire(parsed, kLimits);
  ASSERT_TRUE(p.ok()) << p.status();
  const RayPacket s = Sample();
  EXPECT_EQ(p->ray.origin, s.ray.origin);  // doubles travel exactly
  EXPECT_EQ(p->ray.dir, s.ray.dir);
  EXPECT_EQ(p->ray.tmax, 7.5);
  EXPECT_EQ(p->ray.skip, 5u);
  EXPECT_TRUE(p->ray.inward);
  EXPECT_EQ(p->best, 41u);
  EXPECT_EQ(p->best_slot, 3u);
  EXPECT_EQ(p->t_best, 3.25);
  EXPECT_EQ(p->ret.wait_id, 99u);
  EXPECT_EQ(p->ray.weight, s.ray.weight);
}

TEST(Wire, FieldsTheModeNeverReadsStayOffTheWire) {
  RayPacket p = Sample();
  p.ray.type = RayType::kReflected;
  p.ray.weight = Vec3(0.25, 0.5, 0.75);
  p.ray.factor = Vec3(0.5, 0.5, 0.25);
  wire::Ray all, acc;
  ToWire(p, all, RecursionMode::kReturn);
  ToWire(p, acc, RecursionMode::kAccumulate);
  EXPECT_LT(acc.ByteSizeLong() + 24, all.ByteSizeLong());
  auto back = FromWire(acc, kLimits);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ray.weight, p.ray.weight);  // what accumulate mode reads
  p.ray.type = RayType::kShadow;
  wire::Ray shadow;
  ToWire(p, shadow, RecursionMode::kReturn);
  const std::vector<Light> lights(1);
  WireLimits with_lights = kLimits;
  with_lights.lights = &lights;
  back = FromWire(shadow, with_lights);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ray.factor, p.ray.factor);  // what return mode reads of a shadow ray
  EXPECT_EQ(back->ray.weight, Vec3(0));
}

TEST(Wire, DefaultsTravelAsAbsentFields) {
  RayPacket p;
  p.ray.type = RayType::kRefracted;
  p.ray.dir = Vec3(0, 0, 1);
  wire::Ray m;
  ToWire(p, m);
  auto back = FromWire(m, kLimits);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(std::isinf(back->ray.tmax));
  EXPECT_EQ(back->best, kNoElement);
  EXPECT_EQ(back->ray.skip, kNoElement);
}

TEST(Wire, BadPacketsAreRejected) {
  auto rejects = [](auto mutate, const char* what) {
    wire::Ray m;
    ToWire(Sample(), m);
    mutate(m);
    auto p = FromWire(m, kLimits);
    ASSERT_FALSE(p.ok()) << what;
    EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument) << what;
  };
  rejects([](wire::Ray& m) { m.set_ox(std::nan("")); }, "NaN origin");
  rejects([](wire::Ray& m) { m.set_dz(INFINITY); }, "infinite direction");
  rejects([](wire::Ray& m) { m.set_dx(5); }, "non-unit direction");
  rejects([](wire::Ray& m) { m.set_type(9); }, "unknown type");
  rejects([](wire::Ray& m) { m.set_pixel(100); }, "pixel outside the image");
  rejects([](wire::Ray& m) { m.set_best_slot(8); }, "unknown slot");
  rejects([](wire::Ray& m) { m.set_best(51); }, "unknown element");
  rejects([](wire::Ray& m) { m.set_tmin(9); }, "tmin beyond tmax");
  rejects([](wire::Ray& m) { m.set_ret_slot(12); }, "unknown return slot");
  rejects([](wire::Ray& m) { m.set_wr(INFINITY); }, "infinite weight");
}

TEST(Wire, BatchesAreCheckedForAddressAndSize) {
  wire::RayBatch b;
  b.set_from_slot(2);
  b.set_to_slot(3);
  ToWire(Sample(), *b.add_rays());
  EXPECT_TRUE(ValidateBatch(b, 3, kLimits).ok());
  EXPECT_FALSE(ValidateBatch(b, 4, kLimits).ok());  // not for this slot
  b.set_from_slot(0);
  auto st = ValidateBatch(b, 3, kLimits);
  EXPECT_NE(st.message().find("unknown sender"), std::string::npos) << st;
  b.set_from_slot(2);
  WireLimits small = kLimits;
  small.max_batch = 1;
  ToWire(Sample(), *b.add_rays());
  st = ValidateBatch(b, 3, small);
  EXPECT_NE(st.message().find("more than 1"), std::string::npos) << st;
  b.mutable_rays(1)->set_oy(NAN);
  st = ValidateBatch(b, 3, kLimits);
  EXPECT_NE(st.message().find("rays[1]"), std::string::npos) << st;
  EXPECT_NE(st.message().find("from slot 2"), std::string::npos) << st;
}

TEST(Wire, ReturnsAreValidated) {
  wire::Return m;
  ToWire(ReturnPacket{{3, 7}, Vec3(0.5), 12}, m);
  auto r = FromWire(m, kLimits);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->to.wait_id, 7u);
  m.set_g(NAN);
  EXPECT_FALSE(FromWire(m, kLimits).ok());
  m.set_g(0);
  m.set_slot(0);
  EXPECT_FALSE(FromWire(m, kLimits).ok());
}

// A primary ray travels as its pixel and sample (plus search state) and
// is rebuilt bit for bit from the camera every node holds.
TEST(Wire, PrimaryRayTravelsAsPixelAndSampleAndIsRebuiltExactly) {
  CameraSpec spec;
  spec.position = Vec3(0.25, 1, 4);
  spec.look_at = Vec3(0, 0.5, 0);
  const Camera cam(spec, {10, 10});
  WireLimits lim = kLimits;
  lim.camera = &cam;
  lim.width = 10;
  lim.seed = 7;
  lim.spp = 4;
  RayPacket p;
  p.ray = MakePrimaryRay(cam, 10, 7, 4, 37, 3);
  p.t_best = 2.5;
  p.best = 9;
  p.best_slot = 2;
  for (RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn}) {
    wire::Ray m;
    ToWire(p, m, mode);
    EXPECT_LE(m.ByteSizeLong(), 24u) << RecursionModeName(mode);
    auto back = FromWire(m, lim);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->ray.origin, p.ray.origin);
    EXPECT_EQ(back->ray.dir, p.ray.dir);
    EXPECT_EQ(back->ray.weight, Vec3(1));
    EXPECT_EQ(back->ray.pixel, 37u);
    EXPECT_EQ(back->ray.sample, 3u);
    EXPECT_EQ(back->t_best, 2.5);
    EXPECT_EQ(back->best, 9u);
  }
  wire::Ray m;
  ToWire(p, m);
  EXPECT_FALSE(FromWire(m, kLimits).ok());  // no camera here
  m.set_sample(4);
  auto beyond = FromWire(m, lim);
  ASSERT_FALSE(beyond.ok());
  EXPECT_NE(beyond.status().message().find("ray.sample 4"), std::string::npos) << beyond.status();
  m.set_sample(1);
  m.set_ox(0.5);  // a primary with geometry of its own is not one
  EXPECT_FALSE(FromWire(m, lim).ok());
}

// A shadow ray travels as its origin and light sample and is aimed again,
// bit for bit, by the receiver; a light or sample that does not exist is
// refused naming it.
TEST(Wire, ShadowRayIsAimedAgainFromItsLightSample) {
  std::vector<Light> lights(2);
  lights[0].position = Vec3(1, 5, -2);
  lights[1].type = Light::Type::kQuad;
  lights[1].corner = Vec3(-1, 4, -1);
  lights[1].edge1 = Vec3(2, 0, 0);
  lights[1].edge2 = Vec3(0, 0, 2);
  lights[1].samples = 16;
  WireLimits lim = kLimits;
  lim.lights = &lights;
  lim.seed = 3;
  for (uint32_t li : {0u, 1u}) {
    RayPacket p = Sample();
    p.ray.type = RayType::kShadow;
    p.ray.light = li;
    p.ray.light_sample = li == 1 ? 11 : 0;
    AimShadowRay(p.ray, lights, 3);
    wire::Ray m;
    ToWire(p, m, RecursionMode::kAccumulate);
    EXPECT_EQ(m.dx(), 0);  // not sent
    EXPECT_FALSE(m.has_tmax());
    auto back = FromWire(m, lim);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->ray.dir, p.ray.dir);
    EXPECT_EQ(back->ray.tmax, p.ray.tmax);
    EXPECT_EQ(back->ray.origin, p.ray.origin);
  }
  RayPacket p = Sample();
  p.ray.type = RayType::kShadow;
  p.ray.light = 1;
  p.ray.light_sample = 16;
  wire::Ray m;
  ToWire(p, m);
  auto bad = FromWire(m, lim);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("ray.light_sample 16"), std::string::npos) << bad.status();
  m.set_light(2);
  m.set_light_sample(0);
  bad = FromWire(m, lim);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("ray.light 2 is no light"), std::string::npos) << bad.status();
}

}  // namespace
}  // namespace treeray
