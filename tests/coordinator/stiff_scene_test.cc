// Stiff scenes that re-centring on the camera cannot make easy, each
// rendered by the cluster (embedded, N = 1 and 7) and compared with an
// independent long-double brute-force render of the same scene file
// (tests/testing/reference_render.h), not with the renderer's own output.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "common/image.h"
#include "tests/testing/reference_render.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using Json = nlohmann::json;
using ::treeray::testing::ReferenceRender;
using ::treeray::testing::SceneFromJson;

Json V3(const Vec3& v) { return Json::array({v.x, v.y, v.z}); }
Json Tri(const Vec3& a, const Vec3& b, const Vec3& c, const std::string& m) {
  return {{"type", "triangle"}, {"vertices", {V3(a), V3(b), V3(c)}}, {"material", m}};
}
// A parallelogram corner + s e1 + t e2 as two triangles.
void Quad(Json& objects, const Vec3& corner, const Vec3& e1, const Vec3& e2, const std::string& m) {
  objects.push_back(Tri(corner, corner + e1, corner + e1 + e2, m));
  objects.push_back(Tri(corner, corner + e1 + e2, corner + e2, m));
}
Json Sphere(const Vec3& c, double r, const std::string& m) {
  return {{"type", "sphere"}, {"center", V3(c)}, {"radius", r}, {"material", m}};
}
Json BoxObj(const Vec3& lo, const Vec3& hi, const std::string& m) {
  return {{"type", "box"}, {"min", V3(lo)}, {"max", V3(hi)}, {"material", m}};
}
Json Base(const Vec3& eye, const Vec3& at, double vfov) {
  Json j;
  j["image"] = {{"width", 64}, {"height", 48}};
  j["camera"] = {{"position", V3(eye)}, {"look_at", V3(at)}, {"vfov_deg", vfov}};
  j["render"] = {
      {"max_depth", 4}, {"ambient", {0.05, 0.05, 0.05}}, {"background", {0.1, 0.2, 0.3}}};
  j["materials"] = {{"white", {{"diffuse", {0.8, 0.8, 0.8}}}},
                    {"red", {{"diffuse", {0.9, 0.1, 0.1}}}},
                    {"blue", {{"diffuse", {0.1, 0.1, 0.9}}}},
                    {"mirror", {{"diffuse", {0.1, 0.1, 0.1}}, {"reflect", {0.8, 0.8, 0.8}}}}};
  j["objects"] = Json::array();
  return j;
}

struct Agreement {
  double max_abs;
  double off_fraction;  // pixels with a channel off by more than 1e-4
};

// Renders `j` on N = 1 and N = 7, in both recursion modes, and compares
// each with the reference.
Agreement RenderAgainstReference(const Json& j) {
  auto scene = SceneFromJson(j.dump());
  EXPECT_TRUE(scene.ok()) << scene.status();
  if (!scene.ok()) return {1e9, 1};
  auto ref = ReferenceRender(*scene);
  EXPECT_TRUE(ref.ok()) << ref.status();
  Agreement worst{0, 0};
  for (RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn})
    for (int nodes : {1, 7}) {
      RenderOptions opt;
      opt.threads = 2;
      opt.nodes = nodes;
      opt.mode = mode;
      auto r = RenderFrame(*scene, opt);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok() || !ref.ok()) return {1e9, 1};
      // TREERAY_STIFF_DUMP=DIR keeps both images for a look.
      if (const char* dir = std::getenv("TREERAY_STIFF_DUMP"); dir != nullptr) {
        const std::string name = ::testing::UnitTest::GetInstance()->current_test_info()->name();
        EXPECT_TRUE(WriteImage(r->image, absl::StrCat(dir, "/", name, "_n", nodes, "_",
                                                      static_cast<int>(mode), ".pfm"))
                        .ok());
        EXPECT_TRUE(WriteImage(*ref, absl::StrCat(dir, "/", name, "_reference.pfm")).ok());
      }
      auto d = CompareImages(r->image, *ref, 1e-4);
      EXPECT_TRUE(d.ok());
      worst.max_abs = std::max(worst.max_abs, d->max_abs);
      worst.off_fraction = std::max(worst.off_fraction, d->differing_fraction);
    }
  return worst;
}

// The scene agrees with the reference everywhere: every channel of every
// pixel within `bound` (1e-4 unless a test says why not), in both modes
// and on both layouts. `what` names the variant in the figure line.
void ExpectAgreement(const Json& j, const std::string& what = "", double bound = 1e-4) {
  const Agreement g = RenderAgainstReference(j);
  std::printf("AGREEMENT %s%s off %.5f max %.4g\n",
              ::testing::UnitTest::GetInstance()->current_test_info()->name(), what.c_str(),
              g.off_fraction, g.max_abs);
  EXPECT_LE(g.max_abs, bound) << what << ": off " << g.off_fraction;
}

// A triangle 2e4 away casts the shadow of its edge across spheres of
// radius 2e-3 next to the camera: the edge's position must be exact to far
// better than the spheres' size (float vertices put it ~1e-3 off).
TEST(StiffScene, FarTriangleShadowEdgeFallsWhereItMust) {
  const Vec3 p0(0, 0, -0.05);
  Json j = Base(Vec3(0, 0.012, 0), Vec3(0, -0.002, -0.05), 60);
  Quad(j["objects"], Vec3(-0.03, -0.004, -0.02), Vec3(0, 0, -0.06), Vec3(0.06, 0, 0), "white");
  for (double x : {-0.007, 0.0, 0.007})
    j["objects"].push_back(Sphere(Vec3(x, -0.002, -0.05), 0.002, "white"));
  const Vec3 u = glm::normalize(Vec3(0.3, 1, 0.5));
  const Vec3 a = glm::normalize(glm::cross(u, Vec3(0, 0, 1))), b = glm::cross(u, a);
  const Vec3 c = p0 + 2e4 * u;  // the occluder's edge passes through p0's line to the light
  j["objects"].push_back(Tri(c - 500.0 * a, c + 500.0 * a, c + 800.0 * b, "white"));
  j["lights"] = {{{"type", "point"}, {"position", V3(p0 + 4e4 * u)}}};
  ExpectAgreement(j);
}

// Ground and mirror triangles with vertices at +-1e5 and objects standing
// on the ground: contact points, thin shadows and reflections as exact as
// the same planes made of small triangles.
TEST(StiffScene, HugeGroundAndMirrorTriangles) {
  Json j = Base(Vec3(0, 1.5, 7), Vec3(0, 0.7, 0), 45);
  j["objects"].push_back(Tri(Vec3(-1e5, 0, -1e5), Vec3(1e5, 0, -1e5), Vec3(1e5, 0, 1e5), "white"));
  j["objects"].push_back(Tri(Vec3(-1e5, 0, -1e5), Vec3(1e5, 0, 1e5), Vec3(-1e5, 0, 1e5), "white"));
  j["objects"].push_back(
      Tri(Vec3(-1e5, -1e5, -6), Vec3(1e5, -1e5, -6), Vec3(0, 1e5, -6), "mirror"));
  j["objects"].push_back(Sphere(Vec3(0, 1, 0), 1, "red"));
  j["objects"].push_back(Sphere(Vec3(2.5, 0.5, 1), 0.5, "blue"));
  j["objects"].push_back(BoxObj(Vec3(-2.5, 0, -1), Vec3(-1.5, 1, 0), "white"));
  j["objects"].push_back(Sphere(Vec3(-1, 0.02, 2), 0.02, "red"));  // a thin shadow
  j["lights"] = {{{"type", "point"}, {"position", {3, 6, 4}}}};
  ExpectAgreement(j);
}

// Objects of 1e-3 at 1e-2 from the camera in the same frame as ones of 1e3
// at 1e4 to 5e4.
TEST(StiffScene, TinyNearAndHugeFarInOneFrame) {
  Json j = Base(Vec3(0, 0, 0), Vec3(0, 0, -1), 40);
  j["objects"].push_back(Sphere(Vec3(-0.0021, 0, -0.01), 0.001, "red"));
  j["objects"].push_back(Sphere(Vec3(0.0021, 0, -0.01), 0.001, "blue"));
  j["objects"].push_back(
      BoxObj(Vec3(-0.0005, -0.003, -0.012), Vec3(0.0005, -0.002, -0.011), "white"));
  j["objects"].push_back(BoxObj(Vec3(-3e3, -2e3, -1.1e4), Vec3(-1e3, 2e3, -1e4), "white"));
  j["objects"].push_back(Sphere(Vec3(3e3, 0, -5e4), 1e3, "mirror"));
  Quad(j["objects"], Vec3(-2e4, -3e3, 1e3), Vec3(0, 0, -7e4), Vec3(4e4, 0, 0), "white");
  j["lights"] = {
      {{"type", "directional"}, {"direction", {-1, -1, -1}}, {"color", {0.7, 0.7, 0.7}}},
      {{"type", "point"}, {"position", {0.003, 0.004, -0.006}}, {"color", {0.5, 0.5, 0.5}}}};
  ExpectAgreement(j);
}

// Layers 1e-6 ... 1e-9 of their distance apart, quads crossing at 1e-7
// rad, a sheet folded by 2.7e-7 rad, and an exact tie: the nearer layer
// shows (the lower id on the tie), nothing speckles.
TEST(StiffScene, NearlyCoplanarStacks) {
  Json j = Base(Vec3(0, 0, 0), Vec3(0, 0, -10), 50);
  Json& o = j["objects"];
  const double depth = 10;
  double x = -4;
  for (double rel : {1e-6, 1e-7, 1e-8, 1e-9}) {
    Quad(o, Vec3(x, 0.2, -depth), Vec3(1.6, 0, 0), Vec3(0, 3, 0), "red");
    Quad(o, Vec3(x + 0.2, 0.4, -depth * (1 + rel)), Vec3(1.6, 0, 0), Vec3(0, 3, 0), "blue");
    x += 2;
  }
  Quad(o, Vec3(-4, -1.5, -depth), Vec3(2.5, 0, 0), Vec3(0, 1.2, 0),
       "red");  // the tie: red has the lower id
  Quad(o, Vec3(-4, -1.5, -depth), Vec3(2.5, 0, 0), Vec3(0, 1.2, 0), "blue");
  const double s = 1e-7;  // crossing at x = 0.5
  o.push_back(Tri(Vec3(-1, -2, -depth - 1.5 * s), Vec3(2, -2, -depth + 1.5 * s),
                  Vec3(2, -0.5, -depth + 1.5 * s), "red"));
  o.push_back(Tri(Vec3(-1, -2, -depth + 1.5 * s), Vec3(2, -2, -depth - 1.5 * s),
                  Vec3(2, -0.5, -depth - 1.5 * s), "blue"));
  const double fold = 2.7e-7;  // hinge at x = 3, folded towards the camera
  o.push_back(Tri(Vec3(2.2, -2, -depth), Vec3(3, -2, -depth), Vec3(3, -0.3, -depth), "white"));
  o.push_back(
      Tri(Vec3(3, -2, -depth), Vec3(3.8, -2, -depth + 0.8 * fold), Vec3(3, -0.3, -depth), "white"));
  j["lights"] = {{{"type", "point"}, {"position", {1, 2, 0}}}};
  ExpectAgreement(j);
}

// A glass slab 1e-6 thick, ior 1.0001 and 4, a total-internal-reflection
// chain to max_depth, a light 1e-4 above a surface, shininess 1e4.
TEST(StiffScene, ExtremeMaterials) {
  Json j = Base(Vec3(0, 1, 6), Vec3(0, 0.5, 0), 50);
  j["render"]["max_depth"] = 12;
  j["materials"]["glass"] = {
      {"diffuse", {0, 0, 0}}, {"transmit", {1, 1, 1}}, {"ior", 1.5}, {"fresnel", true}};
  j["materials"]["air"] = {
      {"diffuse", {0, 0, 0}}, {"transmit", {1, 1, 1}}, {"ior", 1.0001}, {"fresnel", true}};
  j["materials"]["dense"] = {
      {"diffuse", {0, 0, 0}}, {"transmit", {1, 1, 1}}, {"ior", 4}, {"fresnel", true}};
  j["materials"]["tir"] = {{"diffuse", {0, 0, 0}}, {"transmit", {0.9, 0.9, 0.9}}, {"ior", 2.4}};
  j["materials"]["sharp"] = {
      {"diffuse", {0.2, 0.2, 0.2}}, {"specular", {1, 1, 1}}, {"shininess", 1e4}};
  Json& o = j["objects"];
  Quad(o, Vec3(-6, 0, 5), Vec3(0, 0, -12), Vec3(12, 0, 0), "white");
  Quad(o, Vec3(-6, 0, -4), Vec3(12, 0, 0), Vec3(0, 5, 0), "red");
  Quad(o, Vec3(-2.5, 0.2, 1), Vec3(1.5, 0, 0), Vec3(0, 1.5, 0), "glass");  // the slab, 1e-6 thick
  Quad(o, Vec3(-2.5, 0.2, 1 - 1e-6), Vec3(1.5, 0, 0), Vec3(0, 1.5, 0), "glass");
  o.push_back(Sphere(Vec3(0.2, 0.6, 0), 0.6, "air"));
  o.push_back(Sphere(Vec3(1.6, 0.5, 0.5), 0.5, "dense"));
  o.push_back(
      BoxObj(Vec3(2.3, 0.01, -1.5), Vec3(3.3, 1.6, -0.5), "tir"));  // not on the floor: no tie
  o.push_back(Sphere(Vec3(-1.2, 0.35, 2.2), 0.35, "sharp"));
  j["lights"] = {{{"type", "point"}, {"position", {2, 5, 4}}, {"color", {0.8, 0.8, 0.8}}},
                 {{"type", "point"},
                  {"position", {-3, 1e-4, 2}},
                  {"color", {0.3, 0.3, 0.3}},
                  {"falloff", "inverse_square"}}};
  ExpectAgreement(j);
}

// 60 identical boxes (and 20 identical spheres and triangles) of different
// materials, seen from afar and in a mirror floor: every pixel shows the
// lowest element id's material, on every layout.
TEST(StiffScene, CoincidentElementsShowTheLowestId) {
  Json j = Base(Vec3(9, 25, 40), Vec3(0, 0.3, 0), 4);
  j["image"] = {{"width", 96}, {"height", 72}};
  Quad(j["objects"], Vec3(-30, 0, 30), Vec3(0, 0, -60), Vec3(60, 0, 0), "mirror");
  for (int i = 0; i < 60; ++i) {
    const std::string m = absl::StrCat("m", i);
    j["materials"][m] = {{"diffuse", {i / 60.0, 1 - i / 60.0, 0.5}}};
    j["objects"].push_back(BoxObj(Vec3(-1, 0.1, -1), Vec3(0, 1, 0), m));
    if (i < 20) {
      j["objects"].push_back(Sphere(Vec3(1, 0.6, 0), 0.5, m));
      j["objects"].push_back(Tri(Vec3(-2, 0.05, 1), Vec3(2, 0.05, 1), Vec3(0, 0.05, -2), m));
    }
  }
  j["lights"] = {{{"type", "point"}, {"position", {2, 4, 3}}}};
  ExpectAgreement(j);
}

// Unit vectors a, b spanning the plane with normal n.
void PlaneAxes(const Vec3& n, Vec3& a, Vec3& b) {
  a = glm::normalize(glm::cross(n, std::abs(n.y) < 0.9 ? Vec3(0, 1, 0) : Vec3(1, 0, 0)));
  b = glm::cross(n, a);
}

// Huge mirror pairs (2e5 wide) tilted off every axis, 2.5 behind small
// objects that they reflect; and a huge tilted ground the objects stand on
// (contacts, shadows). Before covers were cut into pieces near the camera,
// the mirror's float plane was off by ~1e-2 here and 37 % of pixels wrong.
TEST(StiffScene, HugeTiltedMirrorsAndGrounds) {
  int variant = 0;
  for (const Vec3 tilt : {Vec3(0.35, 0.45, 0.82), Vec3(0.2, 0.6, 0.77), Vec3(0.41, 0.33, 0.85)}) {
    Json j = Base(Vec3(0.7, 1.3, 6), Vec3(0, 0, -2.5), 40);
    const Vec3 n = glm::normalize(tilt);
    Vec3 a, b;
    PlaneAxes(n, a, b);
    const double size = 1e5;
    const Vec3 q(0, 0, -2.5);
    Quad(j["objects"], q - size * a - size * b, 2 * size * a, 2 * size * b, "mirror");
    j["objects"].push_back(Sphere(Vec3(0, 0.5, 0), 0.5, "red"));
    j["objects"].push_back(BoxObj(Vec3(-1.5, 0, -0.5), Vec3(-0.8, 0.7, 0.2), "blue"));
    j["lights"] = {{{"type", "point"}, {"position", {3, 6, 4}}}};
    ExpectAgreement(j, absl::StrCat(" mirror ", variant++));
  }
  // A huge ground tilted off every axis; the objects rest on it.
  const Vec3 up = glm::normalize(Vec3(0.03, 1, -0.05));
  Vec3 a, b;
  PlaneAxes(up, a, b);
  Json j = Base(Vec3(0, 1.5, 7), Vec3(0, 0.5, 0), 45);
  Quad(j["objects"], -1e5 * a - 1e5 * b, 2e5 * a, 2e5 * b, "white");
  j["objects"].push_back(Sphere(up * 1.0, 1, "red"));  // touching the ground at the origin
  j["objects"].push_back(
      Sphere(Vec3(2, 0, 1) + up * (0.5 - glm::dot(up, Vec3(2, 0, 1))), 0.5, "mirror"));
  j["objects"].push_back(
      Sphere(Vec3(-1, 0, 2) + up * (0.02 - glm::dot(up, Vec3(-1, 0, 2))), 0.02, "blue"));
  j["lights"] = {{{"type", "point"}, {"position", {3, 6, 4}}}};
  ExpectAgreement(j, " ground");
}

// min_weight knife edges: path weights within 1e-8 of the threshold on
// either side (and on it), through glass with Fresnel and through two
// mirror bounces. The spawn test is decided on the exact products in
// double (a float rounding of the weights before it saw 0.5f * 0.5f =
// 0.25, not > 0.25, and rendered the glass black).
TEST(StiffScene, MinWeightKnifeEdges) {
  for (const double delta : {-1e-8, -1e-9, 0.0, 2e-9, 1e-8}) {
    // Glass: two interfaces at near-normal incidence; (1 - F)^2 t^2 against 0.25.
    Json j = Base(Vec3(0, 0, 4), Vec3(0, 0, 0), 30);
    j["render"]["min_weight"] = 0.25;
    j["materials"]["knife"] = {{"diffuse", {0, 0, 0}},
                               {"transmit", {0.5 + delta, 0.5 + delta, 0.5 + delta}},
                               {"ior", 1.0001},
                               {"fresnel", true}};
    j["objects"].push_back(Sphere(Vec3(0, 0, 0), 1, "knife"));
    Quad(j["objects"], Vec3(-4, -4, -3), Vec3(8, 0, 0), Vec3(0, 8, 0), "red");
    j["lights"] = {{{"type", "point"}, {"position", {0, 0, 3}}}};
    ExpectAgreement(j, absl::StrCat(" glass ", delta));
    // Two mirrors at right angles: weight r^2 after two bounces.
    Json m = Base(Vec3(0, 0, 5), Vec3(0, 0, 0), 30);
    m["render"]["min_weight"] = 0.25;
    m["materials"]["half"] = {{"diffuse", {0, 0, 0}},
                              {"reflect", {0.5 + delta, 0.5 + delta, 0.5 + delta}}};
    Quad(m["objects"], Vec3(-2, -2, 0), Vec3(2, 0, -2), Vec3(0, 4, 0), "half");
    Quad(m["objects"], Vec3(0, -2, -2), Vec3(2, 0, 2), Vec3(0, 4, 0), "half");
    m["objects"].push_back(
        Sphere(Vec3(0, 0, 5.5), 0.4, "blue"));  // behind the camera, seen after two bounces
    Quad(m["objects"], Vec3(-8, -8, 8), Vec3(16, 0, 0), Vec3(0, 16, 0), "red");
    m["lights"] = {{{"type", "point"}, {"position", {0, 3, 4}}}};
    ExpectAgreement(m, absl::StrCat(" mirrors ", delta));
  }
}

// A small pyramid's face seen 0.01 to 5 degrees off its plane, at scales
// 1e-3, 1 and 1e4, in a scene that also holds a triangle at least 2e4
// away: that far triangle makes the covers' margin large, and a face's
// hits were once refused for float error the bound did not allow for.
TEST(StiffScene, GrazingEdgesAtEveryAngle) {
  for (const double scale : {1e-3, 1.0, 1e4})
    for (const double degrees : {0.01, 0.05, 0.3, 1.43, 5.0}) {
      Json j = Base(Vec3(0, 0, 0), Vec3(0, 0, -1), 20);  // the camera is set below
      const double h = 0.5 * scale;
      const Vec3 p(0, 0, -5 * scale);
      Json& o = j["objects"];
      const Vec3 apex = p + Vec3(0, h, 0);
      const Vec3 b0 = p + Vec3(-h, -h, h), b1 = p + Vec3(h, -h, h), b2 = p + Vec3(h, -h, -h),
                 b3 = p + Vec3(-h, -h, -h);
      o.push_back(Tri(b0, b1, apex, "red"));
      o.push_back(Tri(b1, b2, apex, "white"));  // the +x face, the one grazed
      o.push_back(Tri(b2, b3, apex, "blue"));
      o.push_back(Tri(b3, b0, apex, "white"));
      o.push_back(Tri(b0, b2, b1, "white"));
      o.push_back(Tri(b0, b3, b2, "white"));
      const Vec3 far = Vec3(2e4, 0, -2e4) * std::max(1.0, scale);
      o.push_back(Tri(far, far + Vec3(std::max(1.0, scale), 0, 0),
                      far + Vec3(0, std::max(1.0, scale), 0), "white"));
      // The eye looks at the +x face's centre along the face, `degrees` off it.
      const Vec3 n = glm::normalize(glm::cross(b2 - b1, apex - b1));
      const Vec3 c = (b1 + b2 + apex) / 3.0;
      const Vec3 along = glm::normalize(Vec3(0, 0, -1) - glm::dot(Vec3(0, 0, -1), n) * n);
      const double rad = degrees * 3.14159265358979323846 / 180;
      const Vec3 eye = c - 8 * h * (std::cos(rad) * along - std::sin(rad) * n);
      j["camera"] = {{"position", V3(eye)}, {"look_at", V3(c)}, {"vfov_deg", 20}};
      j["lights"] = {{{"type", "point"}, {"position", V3(p + Vec3(3 * h, 4 * h, 6 * h))}}};
      ExpectAgreement(j, absl::StrCat(" scale ", scale, " at ", degrees, " deg"));
    }
}

}  // namespace
}  // namespace treeray
