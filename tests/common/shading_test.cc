#include "common/shading.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "coordinator/embedded_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using Json = nlohmann::json;

// A floor facing up, seen from above, lit by what the test adds.
Json FloorScene() {
  return Json::parse(R"({
    "image": {"width": 16, "height": 12},
    "camera": {"position": [0, 3, 3], "look_at": [0, 0, 0], "vfov_deg": 30},
    "materials": {"m": {"diffuse": [0.5, 0.5, 0.5]}},
    "objects": [
      {"type": "triangle", "vertices": [[-50, 0, -50], [50, 0, 50], [50, 0, -50]], "material": "m"},
      {"type": "triangle", "vertices": [[-50, 0, -50], [-50, 0, 50], [50, 0, 50]], "material": "m"}
    ]})");
}

FrameResult Render(const Json& j, RecursionMode mode = RecursionMode::kAccumulate) {
  auto scene = ::treeray::testing::SceneFromJson(j.dump());
  EXPECT_TRUE(scene.ok()) << scene.status();
  RenderOptions o;
  o.mode = mode;
  o.threads = 1;
  auto r = RenderFrame(*scene, o);
  EXPECT_TRUE(r.ok()) << r.status();
  return *std::move(r);
}

uint64_t Rays(const FrameResult& r, RayType t) {
  return r.stats.counters.rays[static_cast<int>(t)];
}

TEST(Shading, PointLightSpawnsOneShadowRayPerHit) {
  Json j = FloorScene();
  j["lights"] = {{{"type", "point"}, {"position", {0, 5, 0}}}};
  FrameResult r = Render(j);
  EXPECT_EQ(Rays(r, RayType::kPrimary), 16u * 12u);
  EXPECT_EQ(Rays(r, RayType::kShadow), r.stats.counters.hits);
  EXPECT_EQ(Rays(r, RayType::kReflected), 0u);
  EXPECT_EQ(Rays(r, RayType::kRefracted), 0u);
}

TEST(Shading, LightBehindTheSurfaceSpawnsNoShadowRay) {
  Json j = FloorScene();
  j["lights"] = {{{"type", "point"}, {"position", {0, -5, 0}}},
                 {{"type", "directional"}, {"direction", {0, 1, 0}}}};
  FrameResult r = Render(j);
  EXPECT_GT(r.stats.counters.hits, 0u);
  EXPECT_EQ(Rays(r, RayType::kShadow), 0u);
  for (const Vec3& p : r.image.pixels) EXPECT_EQ(p, Vec3(0));
}

TEST(Shading, MirrorWithoutDiffuseRunsNoLightLoop) {
  Json j = FloorScene();
  j["materials"]["m"] = {{"diffuse", {0, 0, 0}}, {"reflect", {0.5, 0.5, 0.5}}};
  j["lights"] = {
      {{"type", "quad"}, {"corner", {-1, 5, -1}}, {"edge1", {2, 0, 0}}, {"edge2", {0, 0, 2}}}};
  FrameResult r = Render(j);
  EXPECT_EQ(Rays(r, RayType::kShadow), 0u);
  EXPECT_EQ(Rays(r, RayType::kReflected), r.stats.counters.hits);
  EXPECT_EQ(Rays(r, RayType::kRefracted), 0u);
}

TEST(Shading, QuadLightTakesItsSamples) {
  Json j = FloorScene();
  j["lights"] = {{{"type", "quad"},
                  {"corner", {-1, 5, -1}},
                  {"edge1", {2, 0, 0}},
                  {"edge2", {0, 0, 2}},
                  {"samples", 9}}};
  FrameResult r = Render(j);
  EXPECT_EQ(Rays(r, RayType::kShadow), 9 * r.stats.counters.hits);
}

TEST(Shading, MaxDepthAndMinWeightLimitSecondaryRays) {
  Json j = FloorScene();
  j["materials"]["m"]["reflect"] = {0.5, 0.5, 0.5};
  j["render"] = {{"max_depth", 0}};
  EXPECT_EQ(Rays(Render(j), RayType::kReflected), 0u);
  j["render"] = {{"max_depth", 5}, {"min_weight", 0.5}};  // weight 0.5 is not > 0.5
  EXPECT_EQ(Rays(Render(j), RayType::kReflected), 0u);
  j["render"] = {{"max_depth", 5}, {"min_weight", 0.49}};
  EXPECT_GT(Rays(Render(j), RayType::kReflected), 0u);
}

TEST(Shading, NoTransmissiveMaterialNoRefractedRay) {
  auto r = ::treeray::testing::RenderProjectScene("bunny.json", 40, 30);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(Rays(*r, RayType::kRefracted), 0u);
  auto c = ::treeray::testing::RenderProjectScene("cornell.json", 40, 40);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_GT(Rays(*c, RayType::kRefracted), 0u);
}

TEST(Shading, LambertAndAmbientAndEmissionValues) {
  // Camera looks straight down at the floor; a point light at the eye,
  // falloff none: the centre pixel is diffuse * (n.l) + ambient * diffuse.
  Json j = FloorScene();
  j["image"] = {{"width", 1}, {"height", 1}};
  j["camera"] = {
      {"position", {0, 2, 0}}, {"look_at", {0, 0, 0}}, {"up", {0, 0, -1}}, {"vfov_deg", 10}};
  j["lights"] = {{{"type", "point"}, {"position", {0, 2, 0}}, {"color", {2, 1, 0.5}}}};
  j["render"] = {{"ambient", {0.1, 0.2, 0.3}}};
  j["materials"]["m"]["emission"] = {0.01, 0, 0};
  FrameResult r = Render(j);
  const Vec3 p = r.image.pixels[0];
  EXPECT_NEAR(p.x, 0.5 * 2 + 0.1 * 0.5 + 0.01, 1e-12);
  EXPECT_NEAR(p.y, 0.5 * 1 + 0.2 * 0.5, 1e-12);
  EXPECT_NEAR(p.z, 0.5 * 0.5 + 0.3 * 0.5, 1e-12);
  // inverse_square at distance 2 divides the light term by 4.
  j["lights"][0]["falloff"] = "inverse_square";
  const Vec3 q = Render(j).image.pixels[0];
  EXPECT_NEAR(q.x, 0.5 * 2 / 4 + 0.1 * 0.5 + 0.01, 1e-12);
}

TEST(Shading, SpecularTermIsZeroBehindTheReflection) {
  Json j = FloorScene();
  j["image"] = {{"width", 1}, {"height", 1}};
  j["camera"] = {
      {"position", {0, 2, 0}}, {"look_at", {0, 0, 0}}, {"up", {0, 0, -1}}, {"vfov_deg", 10}};
  j["materials"]["m"] = {{"diffuse", {0, 0, 0}}, {"specular", {1, 1, 1}}, {"shininess", 0}};
  // Oblique view; the light's mirror direction points away from the eye
  // (r.v < 0), so even shininess 0 gives no highlight (no 0^0).
  j["camera"] = {{"position", {0, 2, 2}}, {"look_at", {0, 0, 0}}, {"vfov_deg", 10}};
  j["lights"] = {{{"type", "directional"}, {"direction", {0, -1, -1.2}}}};
  EXPECT_EQ(Render(j).image.pixels[0], Vec3(0));
  // Light at the eye: mirror direction is the view, highlight = 1.
  j["lights"] = {{{"type", "point"}, {"position", {0, 2, 0}}}};
  EXPECT_NEAR(Render(j).image.pixels[0].x, 1.0, 1e-12);
}

TEST(Shading, EmissionIsCountedAtMaxDepth) {
  Json j = FloorScene();
  j["image"] = {{"width", 1}, {"height", 1}};
  j["camera"] = {
      {"position", {0, 2, 0}}, {"look_at", {0, 0, 0}}, {"up", {0, 0, -1}}, {"vfov_deg", 10}};
  j["render"] = {{"max_depth", 0}};
  j["materials"]["m"] = {
      {"diffuse", {0, 0, 0}}, {"emission", {0.25, 0.5, 1}}, {"reflect", {1, 1, 1}}};
  EXPECT_EQ(Render(j).image.pixels[0], Vec3(0.25, 0.5, 1));
}

TEST(Shading, SmoothNormalFallsBackWhenItFacesAway) {
  Element e;
  e.kind = ElementKind::kTriangle;
  e.v = {Vec3(-1, 0, -1), Vec3(1, 0, -1), Vec3(0, 0, 1)};  // n_g = (0,-1,0)... ccw from below
  e.smooth = true;
  // Bent normals nearly in-plane, leaning away from the viewer.
  e.n = {glm::normalize(Vec3(1, 0.05, 0)), glm::normalize(Vec3(1, 0.05, 0)),
         glm::normalize(Vec3(1, 0.05, 0))};
  ElementHit h;
  h.t = 1;
  h.b1 = h.b2 = 0.3;
  const Vec3 dir = glm::normalize(Vec3(1, -1, 0));  // from above, moving +x
  SurfacePoint sp = MakeSurfacePoint(e, Vec3(-1, 1, 0), dir, h);
  // n_f is up (viewer's side); the interpolated normal has n.v < 0: use n_f.
  EXPECT_NEAR(sp.n.y, 1, 1e-12);
  // A normal that merely points down is turned to the viewer's side.
  e.n = {Vec3(0, -1, 0), Vec3(0, -1, 0), Vec3(0, -1, 0)};
  sp = MakeSurfacePoint(e, Vec3(-1, 1, 0), dir, h);
  EXPECT_NEAR(sp.n.y, 1, 1e-12);
}

TEST(Shading, SelfIntersectionAvoidedAtLargeAndTinyScales) {
  // A lit floor 1e5 away from the origin and one 1e-4 in size: no shadow
  // ray may hit the surface it leaves.
  for (double scale : {1e5, 1e-4}) {
    Json j = FloorScene();
    const double off = scale > 1 ? scale : 0;
    const double s = scale > 1 ? 1 : scale;
    j["camera"]["position"] = {off, off + 3 * s, off + 3 * s};
    j["camera"]["look_at"] = {off, off, off};
    for (int t = 0; t < 2; ++t)
      for (int k = 0; k < 3; ++k)
        for (int a = 0; a < 3; ++a) {
          double v = j["objects"][t]["vertices"][k][a].get<double>();
          j["objects"][t]["vertices"][k][a] = off + v * s;
        }
    j["lights"] = {{{"type", "directional"}, {"direction", {0.3, -1, 0.2}}}};
    FrameResult r = Render(j);
    EXPECT_GT(Rays(r, RayType::kShadow), 0u) << scale;
    EXPECT_EQ(r.stats.counters.shadow_blocked, 0u) << scale;
  }
}

TEST(Shading, MissReturnsBackgroundAndQuadLightIsInvisible) {
  Json j = FloorScene();
  j["objects"] = Json::array();
  j["render"] = {{"background", {0.1, 0.2, 0.3}}};
  // The camera looks straight at a quad light: it is not geometry.
  j["lights"] = {
      {{"type", "quad"}, {"corner", {-1, -1, -1}}, {"edge1", {2, 0, 0}}, {"edge2", {0, 2, 0}}}};
  j["camera"] = {{"position", {0, 0, 5}}, {"look_at", {0, 0, 0}}, {"vfov_deg", 30}};
  FrameResult r = Render(j);
  for (const Vec3& p : r.image.pixels) EXPECT_EQ(p, Vec3(0.1, 0.2, 0.3));
  EXPECT_EQ(r.stats.counters.hits, 0u);
}

TEST(Shading, SurfacesAreTwoSided) {
  // The floor seen from below, lit from below: lit exactly like from above.
  Json above = FloorScene(), below = FloorScene();
  above["image"] = below["image"] = {{"width", 1}, {"height", 1}};
  above["camera"] = {
      {"position", {0, 2, 0}}, {"look_at", {0, 0, 0}}, {"up", {0, 0, -1}}, {"vfov_deg", 10}};
  below["camera"] = {
      {"position", {0, -2, 0}}, {"look_at", {0, 0, 0}}, {"up", {0, 0, -1}}, {"vfov_deg", 10}};
  above["lights"] = {{{"type", "point"}, {"position", {0, 2, 0}}}};
  below["lights"] = {{{"type", "point"}, {"position", {0, -2, 0}}}};
  const Vec3 a = Render(above).image.pixels[0], b = Render(below).image.pixels[0];
  EXPECT_GT(a.x, 0.4);
  EXPECT_NEAR(a.x, b.x, 1e-12);
}

TEST(Shading, TransmissiveElementsBlockLight) {
  // A glass sphere between the light and the floor casts a full shadow.
  Json j = FloorScene();
  j["image"] = {{"width", 1}, {"height", 1}};
  j["camera"] = {{"position", {0, 0.5, 3}}, {"look_at", {0, 0, 0}}, {"vfov_deg", 1}};
  j["materials"]["glass"] = {{"diffuse", {0, 0, 0}}, {"transmit", {1, 1, 1}}, {"ior", 1.0}};
  j["objects"].push_back(
      {{"type", "sphere"}, {"center", {0, 2, 0}}, {"radius", 0.5}, {"material", "glass"}});
  j["lights"] = {{{"type", "directional"}, {"direction", {0, -1, 0}}}};
  FrameResult r = Render(j);
  EXPECT_EQ(r.image.pixels[0], Vec3(0));
  EXPECT_EQ(r.stats.counters.shadow_blocked, 1u);
}

// A bent shading normal can reflect a ray below the geometric surface: it
// then starts on the side it travels to and goes on past the triangle it
// left (never hitting it again), as SCENE_FORMAT.md's offset rule says.
TEST(Shading, ReflectedRayLeavesOnTheSideItTravelsTo) {
  constexpr double kDeg = 3.141592653589793 / 180;
  std::vector<Material> materials(1);
  materials[0].diffuse = Vec3(0);
  materials[0].reflect = Vec3(1);
  std::vector<Light> lights;
  ShadingContext ctx{&materials, &lights, RenderSettings{}};
  Element e;
  e.kind = ElementKind::kTriangle;
  e.v = {Vec3(-1, 0, -1), Vec3(0, 0, 1), Vec3(1, 0, -1)};  // n_g = +y
  e.smooth = true;
  // 8 degrees away from a viewer 10 degrees above the surface: still on
  // the viewer's side (n.v > 0), but the mirror direction dips below.
  const Vec3 bent(std::sin(8 * kDeg), std::cos(8 * kDeg), 0);
  e.n = {bent, bent, bent};
  RayWork ray;
  ray.dir = Vec3(std::cos(10 * kDeg), -std::sin(10 * kDeg), 0);
  ray.origin = Vec3(0.1, 0, 0.2) - 3.0 * ray.dir;  // hits (0.1, 0, 0.2) from above
  std::vector<RayWork> spawned;
  Shade(ctx, ray, e, 7, 3.0, spawned);
  ASSERT_EQ(spawned.size(), 1u);
  const RayWork& r = spawned[0];
  EXPECT_EQ(r.type, RayType::kReflected);
  ASSERT_LT(r.dir.y, 0) << "the bent normal sends the reflection below the surface";
  EXPECT_LT(r.origin.y, 0) << "so it starts below it";
  EXPECT_EQ(r.skip, 7u);
  EXPECT_FALSE(IntersectElement(e, 7, SegmentOf(r)).has_value());
}

// A hit aims its shadow rays at light samples it works out once per light;
// a node that receives one decodes only the light and sample index and aims
// it again (AimShadowRay, cluster/ray_wire.cc). Both must give the same
// bits, or an image would depend on where its rays were shaded.
TEST(Shading, ShadowRaysAimedAtAHitAreAimedAlikeWhereTheyArrive) {
  std::vector<Material> materials(1);
  materials[0].diffuse = Vec3(0.8);
  std::vector<Light> lights(5);
  lights[0].type = Light::Type::kPoint;
  lights[0].position = Vec3(0.3, 4, -0.2);
  lights[1].type = Light::Type::kDirectional;
  lights[1].direction = glm::normalize(Vec3(0.2, -1, 0.1));
  for (int i : {2, 3, 4}) {
    lights[i].type = Light::Type::kQuad;
    lights[i].corner = Vec3(-0.5 + 0.1 * i, 3, -0.5);
    lights[i].edge1 = Vec3(1, 0, 0);
    lights[i].edge2 = Vec3(0, 0.1, 1);
  }
  lights[2].samples = 16;  // a jittered grid
  lights[3].samples = 10;  // a rotated lattice
  lights[4].samples = 1;
  RenderSettings settings;
  settings.seed = 12345;
  ShadingContext ctx{&materials, &lights, settings};
  Element e;
  e.kind = ElementKind::kTriangle;
  e.v = {Vec3(-2, 0, -2), Vec3(0, 0, 2), Vec3(2, 0, -2)};  // n_g = +y, lit from above
  int shadow_rays = 0;
  for (uint32_t pixel : {0u, 77u, 4095u}) {
    RayWork ray;
    ray.pixel = pixel;
    ray.sample = pixel % 3;
    ray.path = 5 * pixel + 1;
    ray.dir = glm::normalize(Vec3(0.1, -1, 0.05));
    ray.origin = Vec3(0.2, 0, 0.1) - 3.0 * ray.dir;
    std::vector<RayWork> spawned;
    Shade(ctx, ray, e, 7, 3.0, spawned);
    for (const RayWork& r : spawned) {
      if (r.type != RayType::kShadow) continue;
      ++shadow_rays;
      RayWork again = r;
      again.dir = Vec3(0);
      again.tmin = again.tmax = -1;
      AimShadowRay(again, lights, settings.seed);
      EXPECT_EQ(again.dir, r.dir) << "light " << r.light << " sample " << r.light_sample;
      EXPECT_EQ(again.tmin, r.tmin);
      EXPECT_EQ(again.tmax, r.tmax) << "light " << r.light << " sample " << r.light_sample;
    }
  }
  EXPECT_EQ(shadow_rays, 3 * (1 + 1 + 16 + 10 + 1));
}

}  // namespace
}  // namespace treeray
