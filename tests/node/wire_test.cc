#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "cluster/ray_wire.h"
#include "cluster/scene_wire.h"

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

// One packet through a batch and back.
wire::RayBatch Encode(const RayPacket& p, RecursionMode mode = RecursionMode::kReturn,
                      size_t* bytes = nullptr) {
  BatchWriter w(2, 3, mode);
  const size_t n = w.Add(p);
  if (bytes != nullptr) *bytes = n;
  return w.Take();
}
absl::StatusOr<RayPacket> RoundTrip(const RayPacket& p, WireLimits lim,
                                    RecursionMode mode = RecursionMode::kReturn,
                                    size_t* bytes = nullptr) {
  lim.mode = mode;
  auto b = DecodeBatch(Encode(p, mode, bytes), 3, lim);
  if (!b.ok()) return b.status();
  if (b->rays.size() != 1) return absl::InternalError("not one ray");
  return b->rays[0];
}

TEST(Wire, RayRoundTripIsExact) {
  auto p = RoundTrip(Sample(), kLimits);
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
  EXPECT_EQ(p->ray.factor, s.ray.factor);  // not floats: sent as doubles, exactly
}

// Weights that are floats take 4 bytes each; others travel as doubles, so
// the codec never changes a value the shading decided with.
TEST(Wire, FloatWeightsTravelInFourBytesOthersExactly) {
  RayPacket p = Sample();
  p.ray.tmax = kInfinity;
  p.ray.weight = Vec3(0.3f, 0.2f, 0.1f);
  p.ray.factor = Vec3(0.9f, 0.8f, 0.7f);
  size_t narrow = 0, wide = 0;
  auto a = RoundTrip(p, kLimits, RecursionMode::kReturn, &narrow);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->ray.weight, p.ray.weight);
  EXPECT_EQ(a->ray.factor, p.ray.factor);
  p.ray.weight = Vec3(0.3, 0.2, 0.1);
  auto b = RoundTrip(p, kLimits, RecursionMode::kReturn, &wide);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->ray.weight, Vec3(0.3, 0.2, 0.1));
  EXPECT_EQ(wide, narrow + 12 + 1);                  // doubles, and the ext byte that says so
  p.ray.weight = Vec3(1e-300, 1e300, 0.5000000007);  // no float: kept
  auto c = RoundTrip(p, kLimits, RecursionMode::kReturn, &wide);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->ray.weight, p.ray.weight);
}

TEST(Wire, FieldsTheModeNeverReadsStayOffTheWire) {
  RayPacket p = Sample();
  p.ray.type = RayType::kReflected;
  p.ray.weight = Vec3(0.25, 0.5, 0.75);
  p.ray.factor = Vec3(0.5, 0.5, 0.25);
  size_t all = 0, acc = 0;
  (void)Encode(p, RecursionMode::kReturn, &all);
  auto back = RoundTrip(p, kLimits, RecursionMode::kAccumulate, &acc);
  EXPECT_EQ(acc + 12, all);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ray.weight, p.ray.weight);  // what accumulate mode reads
  p.ray.type = RayType::kShadow;
  const std::vector<Light> lights(1);
  WireLimits with_lights = kLimits;
  with_lights.lights = &lights;
  back = RoundTrip(p, with_lights, RecursionMode::kReturn);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ray.factor, p.ray.factor);  // what return mode reads of a shadow ray
  EXPECT_EQ(back->ray.weight, Vec3(0));
}

TEST(Wire, DefaultsTravelAsAbsentFields) {
  RayPacket p;
  p.ray.type = RayType::kRefracted;
  p.ray.dir = Vec3(0, 0, 1);
  size_t bytes = 0;
  auto back = RoundTrip(p, kLimits, RecursionMode::kAccumulate, &bytes);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(std::isinf(back->ray.tmax));
  EXPECT_EQ(back->best, kNoElement);
  EXPECT_EQ(back->ray.skip, kNoElement);
  // flags pixel sample depth path, origin dir weight, no route stops
  EXPECT_EQ(bytes, 5u + 24 + 24 + 12 + 1);
}

TEST(Wire, BadPacketsAreRejected) {
  auto rejects = [](auto mutate, const char* what) {
    RayPacket p = Sample();
    mutate(p);
    auto back = RoundTrip(p, kLimits);
    ASSERT_FALSE(back.ok()) << what;
    EXPECT_EQ(back.status().code(), absl::StatusCode::kInvalidArgument) << what;
    EXPECT_NE(back.status().message().find("rays[0]"), std::string::npos) << back.status();
  };
  rejects([](RayPacket& p) { p.ray.origin.x = std::nan(""); }, "NaN origin");
  rejects([](RayPacket& p) { p.ray.dir.z = INFINITY; }, "infinite direction");
  rejects([](RayPacket& p) { p.ray.dir.x = 5; }, "non-unit direction");
  rejects([](RayPacket& p) { p.ray.pixel = 100; }, "pixel outside the image");
  rejects([](RayPacket& p) { p.best_slot = 8; }, "unknown slot");
  rejects([](RayPacket& p) { p.best = 51; }, "unknown element");
  rejects([](RayPacket& p) { p.ray.tmin = 9; }, "tmin beyond tmax");
  rejects([](RayPacket& p) { p.ret.slot = 12; }, "unknown return slot");
  rejects([](RayPacket& p) { p.ray.weight.x = INFINITY; }, "infinite weight");
  rejects([](RayPacket& p) { p.ray.depth = 9; }, "depth beyond max_depth");
  rejects([](RayPacket& p) { p.ray.skip = 50; }, "skip is no element");
  rejects([](RayPacket& p) { p.route = {3, 8}; }, "route stop is no slot");
  rejects([](RayPacket& p) { p.route.assign(8, 1); }, "longer route than slots");
  rejects([](RayPacket& p) { p.phase = RayPacket::Phase::kShade, p.route = {2}; },
          "shaded with stops to go");
}

TEST(Wire, RouteTravelsInOrder) {
  RayPacket p = Sample();
  p.route = {7, 2, 5};
  auto back = RoundTrip(p, kLimits);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->route, p.route);
}

// A batch is checked for its address, its size and every record; a bad
// or truncated record fails it naming the sender and the record.
TEST(Wire, BatchesAreCheckedForAddressSizeAndEveryRecord) {
  BatchWriter w(2, 3, RecursionMode::kReturn);
  w.Add(Sample());
  w.Add(ReturnPacket{{3, 7}, Vec3(0.5), 12});  // in any order: rays go first
  w.Add(Sample());
  const wire::RayBatch good = w.Take();
  EXPECT_EQ(good.ray_count(), 2u);
  EXPECT_EQ(good.return_count(), 1u);
  auto ok = DecodeBatch(good, 3, kLimits);
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->returns[0].to.slot, 3u);
  EXPECT_EQ(ok->returns[0].value, Vec3(0.5));
  EXPECT_FALSE(DecodeBatch(good, 4, kLimits).ok());  // not for this slot
  wire::RayBatch b = good;
  b.set_from_slot(0);
  auto st = DecodeBatch(b, 3, kLimits).status();
  EXPECT_NE(st.message().find("unknown sender"), std::string::npos) << st;
  WireLimits small = kLimits;
  small.max_batch = 2;
  st = DecodeBatch(good, 3, small).status();
  EXPECT_NE(st.message().find("more than 2"), std::string::npos) << st;
  // The second ray's origin corrupted: x is the 8 bytes after its flags,
  // ext, pixel, sample, depth, path and skip.
  b = good;
  size_t one = 0;
  (void)Encode(Sample(), RecursionMode::kReturn, &one);
  std::string rec = b.records();
  const double nan = std::nan("");
  std::memcpy(&rec[one + 7], &nan, 8);
  b.set_records(rec);
  st = DecodeBatch(b, 3, kLimits).status();
  EXPECT_NE(st.message().find("rays[1]"), std::string::npos) << st;
  EXPECT_NE(st.message().find("from slot 2"), std::string::npos) << st;
  // Truncated anywhere: refused, never read past the end.
  for (size_t cut = 0; cut < good.records().size(); ++cut) {
    b = good;
    b.set_records(good.records().substr(0, cut));
    EXPECT_FALSE(DecodeBatch(b, 3, kLimits).ok()) << cut;
  }
  b = good;
  b.set_records(good.records() + "x");
  EXPECT_FALSE(DecodeBatch(b, 3, kLimits).ok());  // bytes beyond the records
}

TEST(Wire, ReturnsAreValidated) {
  auto decode = [](const ReturnPacket& r) {
    BatchWriter w(2, 3, RecursionMode::kReturn);
    w.Add(r);
    return DecodeBatch(w.Take(), 3, kLimits);
  };
  auto r = decode(ReturnPacket{{3, 7}, Vec3(0.5), 12});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->returns[0].to.wait_id, 7u);
  EXPECT_FALSE(decode(ReturnPacket{{3, 7}, Vec3(0.5, NAN, 0), 12}).ok());
  auto far = decode(ReturnPacket{{3, 7}, Vec3(0.5), 100});
  ASSERT_FALSE(far.ok());
  EXPECT_NE(far.status().message().find("returns[0]"), std::string::npos) << far.status();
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
    size_t bytes = 0;
    auto back = RoundTrip(p, lim, mode, &bytes);
    EXPECT_LE(bytes, 16u) << RecursionModeName(mode);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->ray.origin, p.ray.origin);
    EXPECT_EQ(back->ray.dir, p.ray.dir);
    EXPECT_EQ(back->ray.weight, Vec3(1));
    EXPECT_EQ(back->ray.pixel, 37u);
    EXPECT_EQ(back->ray.sample, 3u);
    EXPECT_EQ(back->t_best, 2.5);
    EXPECT_EQ(back->best, 9u);
  }
  EXPECT_FALSE(RoundTrip(p, kLimits).ok());  // no camera here
  p.ray.sample = 4;
  auto beyond = RoundTrip(p, lim);
  ASSERT_FALSE(beyond.ok());
  EXPECT_NE(beyond.status().message().find("ray.sample 4"), std::string::npos) << beyond.status();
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
    size_t bytes = 0;
    auto back = RoundTrip(p, lim, RecursionMode::kAccumulate, &bytes);
    // flags pixel sample depth path skip, origin, light and its sample,
    // the weight as floats, then the best hit and return address Sample()
    // gives it: no direction, no interval.
    EXPECT_EQ(bytes, 6u + 24 + 2 + 12 + 10 + 2 + 1);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->ray.dir, p.ray.dir);
    EXPECT_EQ(back->ray.tmax, p.ray.tmax);
    EXPECT_EQ(back->ray.origin, p.ray.origin);
  }
  RayPacket p = Sample();
  p.ray.type = RayType::kShadow;
  p.ray.light = 1;
  p.ray.light_sample = 16;
  auto bad = RoundTrip(p, lim);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("ray.light_sample 16"), std::string::npos) << bad.status();
  p.ray.light = 2;
  p.ray.light_sample = 0;
  bad = RoundTrip(p, lim);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("ray.light 2 is no light"), std::string::npos)
      << bad.status();
}

}  // namespace
}  // namespace treeray

namespace treeray {
namespace {

// A textured triangle's corners' texture coordinates travel with it, bit
// for bit; a record that gives them to a sphere, or gives one that is not
// finite, is refused naming the element.
TEST(Wire, TexturedTrianglesCarryTheirUvsExactly) {
  Element t;
  t.v = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  t.has_uv = true;
  t.uv = {TexCoord{0.1f, -3.5f}, TexCoord{1e-30f, 2.0f}, TexCoord{-0.0f, 7.25f}};
  Element plain = t;
  plain.has_uv = false;
  ElementBatchWriter w;
  w.Add(0, t);
  const size_t textured_bytes = w.bytes();
  w.Add(1, plain);
  EXPECT_EQ(textured_bytes - (w.bytes() - textured_bytes), 24u);  // six floats, no more
  std::vector<Element> got;
  ASSERT_TRUE(DecodeElements(w.Take(), 2, 1, [&](ElementId, const Element& e, absl::string_view) {
                got.push_back(e);
                return absl::OkStatus();
              }).ok());
  ASSERT_EQ(got.size(), 2u);
  EXPECT_TRUE(got[0].has_uv);
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 2; ++c)
      EXPECT_EQ(std::memcmp(&got[0].uv[k][c], &t.uv[k][c], sizeof(float)), 0) << k << c;
  EXPECT_FALSE(got[1].has_uv);

  auto refused = [](const wire::ElementBatch& b) {
    return DecodeElements(
        b, 2, 1, [](ElementId, const Element&, absl::string_view) { return absl::OkStatus(); });
  };
  Element nan_uv = t;
  nan_uv.uv[1][0] = std::nanf("");
  w.Add(0, nan_uv);
  absl::Status st = refused(w.Take());
  EXPECT_NE(st.message().find("element 0: uv: not finite"), std::string::npos) << st;
  Element sphere;
  sphere.kind = ElementKind::kSphere;
  sphere.radius = 1;
  w.Add(1, sphere);
  wire::ElementBatch b = w.Take();
  (*b.mutable_records())[0] = static_cast<char>((*b.mutable_records())[0] | (1 << 4));
  st = refused(b);
  EXPECT_NE(st.message().find("only a triangle has texture coordinates"), std::string::npos) << st;
}

// A map's texture-coordinate transform travels as its six doubles, bit for
// bit, and not at all when it is the identity; a malformed one is refused.
TEST(Wire, MapTransformsTravelExactlyAndOnlyWhereThereAreSome) {
  Material m;
  m.base_map = 0;
  m.emission_map = 1;
  m.base_uv = UvTransform::FromOffsetRotationScale(0.125, -0.25, 0.3, 1.25, 0.75);
  wire::Material w;
  ToWire(m, w);
  EXPECT_EQ(w.base_uv_size(), 6);
  EXPECT_EQ(w.emission_uv_size(), 0);
  auto back = FromWire(w, 3);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(std::memcmp(back->base_uv.m.data(), m.base_uv.m.data(), sizeof m.base_uv.m), 0);
  EXPECT_TRUE(back->emission_uv.identity());

  wire::Material five = w;
  five.mutable_base_uv()->RemoveLast();
  absl::StatusOr<Material> bad = FromWire(five, 3);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("materials[3].base_uv: 5 numbers, not 6"),
            std::string::npos)
      << bad.status();
  wire::Material inf = w;
  inf.mutable_emission_uv()->Add(w.base_uv().begin(), w.base_uv().end());
  inf.mutable_emission_uv()->Set(4, std::numeric_limits<double>::infinity());
  bad = FromWire(inf, 3);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("materials[3].emission_uv[4] is not finite or beyond 2^32"),
            std::string::npos)
      << bad.status();
}

}  // namespace
}  // namespace treeray
