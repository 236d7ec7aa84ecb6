// Golden images and invariance: renders compared with an image-difference
// tolerance, never byte for byte.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "cli/model_scene.h"
#include "common/image.h"
#include "common/scene_loader.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::RenderProjectScene;

std::string GoldenPath(const std::string& name) {
  return std::string(TREERAY_SOURCE_DIR) + "/tests/golden/" + name + ".png";
}

// `image` against tests/golden/NAME.png; TREERAY_UPDATE_GOLDEN=1 rewrites it.
void ExpectMatchesGolden(const Image& image, const std::string& name) {
  const std::string golden = GoldenPath(name);
  if (std::getenv("TREERAY_UPDATE_GOLDEN") != nullptr) {
    ASSERT_TRUE(WriteImage(image, golden).ok());
    GTEST_SKIP() << "rewrote " << golden;
  }
  auto want = ReadImage(golden);
  ASSERT_TRUE(want.ok()) << want.status();
  auto d = CompareImagesClamped(image, *want, 2.0 / 255);
  ASSERT_TRUE(d.ok()) << d.status();
  // 8-bit quantisation alone gives RMSE ~1e-3; edges may flip by a pixel.
  EXPECT_LT(d->rmse, 0.01) << name;
  EXPECT_LT(d->differing_fraction, 0.01) << name;
}

struct GoldenCase {
  std::string scene;
  int width, height;
};

void PrintTo(const GoldenCase& c, std::ostream* os) {
  *os << c.scene << " " << c.width << "x" << c.height;
}

class GoldenTest : public ::testing::TestWithParam<GoldenCase> {};

TEST_P(GoldenTest, MatchesGoldenWithinTolerance) {
  const GoldenCase& c = GetParam();
  auto r = RenderProjectScene(c.scene + ".json", c.width, c.height);
  ASSERT_TRUE(r.ok()) << r.status();
  ExpectMatchesGolden(r->image, c.scene);
}

INSTANTIATE_TEST_SUITE_P(
    Scenes, GoldenTest,
    ::testing::Values(GoldenCase{"cornell", 96, 96}, GoldenCase{"cornell-obj", 96, 96},
                      GoldenCase{"spheres", 96, 72}, GoldenCase{"suzanne", 96, 72},
                      GoldenCase{"stiff-base", 96, 72}, GoldenCase{"stiff-grazing", 96, 72},
                      GoldenCase{"stiff-samebox", 96, 72}, GoldenCase{"stiff-degenerate", 96, 72},
                      GoldenCase{"spot", 96, 72}, GoldenCase{"cornell-mtl", 96, 96},
                      GoldenCase{"gltf-shelf", 96, 72}, GoldenCase{"gltf-textured", 96, 72}),
    [](const ::testing::TestParamInfo<GoldenCase>& i) {
      std::string n = i.param.scene;
      std::replace(n.begin(), n.end(), '-', '_');
      return n;
    });

// The Khronos sample for KHR_texture_transform (assimp-testmodels), framed
// as `treeray render` frames a model: each offset quad shows its check
// mark and each arrow points at its green marker (README: "Models"). A map
// turned the other way points the arrows at the red markers, and a
// transform left out shows yellow ones: either moves many pixels.
TEST(GoldenModel, TheKhronosTextureTransformSampleMatchesGolden) {
  const std::string sample =
      "/usr/share/assimp/models/glTF2/textureTransform/TextureTransformTest.gltf";
  if (!std::filesystem::exists(sample)) GTEST_SKIP() << "assimp-testmodels is not installed";
  auto json = ModelSceneJson(sample, 120, 80);
  ASSERT_TRUE(json.ok()) << json.status();
  auto scene = ::treeray::testing::SceneFromJson(
      json->json, std::filesystem::path(sample).parent_path().string());
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_TRUE(scene->notes.empty()) << scene->notes[0];
  RenderOptions o;
  o.threads = 2;
  auto r = RenderFrame(*std::move(scene), o);
  ASSERT_TRUE(r.ok()) << r.status();
  ExpectMatchesGolden(r->image, "texture-transform-test");
}

// stiff-far and stiff-tiny must render like stiff-base.
TEST(Invariance, FarAndTinyRenderLikeBase) {
  auto base = RenderProjectScene("stiff-base.json", 160, 120);
  ASSERT_TRUE(base.ok()) << base.status();
  for (const char* other : {"stiff-far.json", "stiff-tiny.json"}) {
    auto r = RenderProjectScene(other, 160, 120);
    ASSERT_TRUE(r.ok()) << r.status();
    auto d = CompareImagesClamped(base->image, r->image, 1.0 / 255);
    ASSERT_TRUE(d.ok());
    EXPECT_LT(d->rmse, 2e-3) << other;
    EXPECT_LT(d->differing_fraction, 2e-3) << other;
  }
}

TEST(Invariance, AccumulateAndReturnModesAgree) {
  for (const char* scene : {"cornell.json", "stiff-base.json", "suzanne.json"}) {
    auto a = RenderProjectScene(scene, 64, 48, RecursionMode::kAccumulate);
    auto b = RenderProjectScene(scene, 64, 48, RecursionMode::kReturn);
    ASSERT_TRUE(a.ok() && b.ok());
    auto d = CompareImages(a->image, b->image);
    ASSERT_TRUE(d.ok());
    EXPECT_LE(d->max_abs, 1e-5) << scene;
  }
}

// The same image, bit for bit, on every layout of the tree of processors:
// hits are decided in double by a test that depends only on the ray and
// the element (common/intersector.h), and pixel sums are exact. No pixel
// allowance: every shared scene and the stiff ones, both recursion modes.
class LayoutTest : public ::testing::TestWithParam<std::string> {};

TEST_P(LayoutTest, BitIdenticalOnEveryLayoutInBothModes) {
  const std::string scene = GetParam() + ".json";
  for (RecursionMode mode : {RecursionMode::kAccumulate, RecursionMode::kReturn}) {
    auto reference = RenderProjectScene(scene, 80, 60, mode, 2, 1);
    ASSERT_TRUE(reference.ok()) << reference.status();
    // Rays routed between slots (ancestors' copies only) on every layout;
    // the whole scene at every slot on two.
    for (const auto& [nodes, whole] : {std::pair{2, false},
                                       {3, false},
                                       {7, false},
                                       {15, false},
                                       {63, false},
                                       {7, true},
                                       {15, true}}) {
      auto r = RenderProjectScene(scene, 80, 60, mode, 2, nodes, whole);
      ASSERT_TRUE(r.ok()) << r.status();
      const std::string what =
          absl::StrCat(scene, " N=", nodes, whole ? " whole" : "", " ", RecursionModeName(mode));
      auto d = CompareImages(reference->image, r->image, 0);
      ASSERT_TRUE(d.ok());
      EXPECT_EQ(d->max_abs, 0) << what << ": " << d->differing_fraction * 100
                               << "% of pixels differ";
      EXPECT_EQ(r->stats.counters.TotalRays(), reference->stats.counters.TotalRays()) << what;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, LayoutTest,
                         ::testing::Values("bunny", "bunny-lod", "cornell", "cornell-obj",
                                           "cornell-mtl", "gltf-shelf", "gltf-textured", "spheres",
                                           "spot", "stanford-dragon", "suzanne", "xyzrgb-dragon",
                                           "stiff-base", "stiff-degenerate", "stiff-far",
                                           "stiff-glass", "stiff-grazing", "stiff-samebox",
                                           "stiff-tiny"),
                         [](const ::testing::TestParamInfo<std::string>& i) {
                           std::string n = i.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

// A textured model in one corner of a field of plain spheres: a slot
// holds texture bytes only where its share or copies have a textured
// element. A slot that held too few could not start the frame (its
// StartFrame checks), so the render succeeding and slots holding none
// show both sides; the image is the one slot's, bit for bit.
TEST(Invariance, TextureBytesFollowTheElements) {
  std::string objects = R"({"type": "gltf", "file": "meshes/tiles.gltf", "name": "model",
      "transform": [0.25, 0, 0, 8, 0, 0.25, 0, 0, 0, 0, 0.25, 8, 0, 0, 0, 1]})";
  // Four times the model's elements, so that the tree's cuts fall mostly
  // among the spheres.
  for (int i = 0; i < 45; ++i)
    for (int j = 0; j < 45; ++j)
      objects += absl::StrCat(R"(, {"type": "sphere", "radius": 0.15, "center": [)", -9 + 0.4 * i,
                              ", 0.15, ", -9 + 0.4 * j, "]}");
  const std::string json = absl::StrCat(
      R"({"image": {"width": 64, "height": 48},
          "camera": {"position": [0, 14, 16], "look_at": [0, 0, 0], "vfov_deg": 50},
          "lights": [{"type": "directional", "direction": [-0.3, -1, -0.4], "color": [1, 1, 1]}],
          "objects": [)",
      objects, "]}");
  auto scene = ::treeray::testing::SceneFromJson(json, ::treeray::testing::SceneDir());
  ASSERT_TRUE(scene.ok()) << scene.status();
  uint64_t all_bytes = 0;
  for (const auto& t : scene->textures) all_bytes += t->bytes();
  RenderOptions one;
  one.threads = 2;
  auto reference = RenderFrame(*scene, one);
  ASSERT_TRUE(reference.ok()) << reference.status();
  ASSERT_EQ(reference->stats.texture_bytes, std::vector<uint64_t>{all_bytes});
  for (int nodes : {7, 15}) {
    RenderOptions o = one;
    o.nodes = nodes;
    o.whole_copy_bytes = 0;  // ancestors' copies only, as a large scene has
    auto r = RenderFrame(*scene, o);
    ASSERT_TRUE(r.ok()) << r.status();
    auto d = CompareImages(reference->image, r->image, 0);
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->max_abs, 0) << "N=" << nodes;
    ASSERT_EQ(r->stats.texture_bytes.size(), static_cast<size_t>(nodes));
    int none = 0, some = 0;
    for (uint64_t b : r->stats.texture_bytes) {
      EXPECT_LE(b, all_bytes);
      (b == 0 ? none : some) += 1;
    }
    EXPECT_GT(some, 0) << "N=" << nodes;
    EXPECT_GE(none, nodes / 2) << "N=" << nodes << ": most slots hold no textured element";
  }
  // A scene without textures asks no slot for any.
  auto plain = RenderProjectScene("spheres.json", 32, 24, RecursionMode::kAccumulate, 2, 7);
  ASSERT_TRUE(plain.ok()) << plain.status();
  EXPECT_TRUE(plain->stats.texture_bytes.empty());
}

TEST(Invariance, RaysTravelBetweenSlotsOnlyWhenTheyMust) {
  auto one = RenderProjectScene("bunny.json", 64, 48, RecursionMode::kAccumulate, 2, 1);
  auto seven = RenderProjectScene("bunny.json", 64, 48, RecursionMode::kAccumulate, 2, 7,
                                  /*whole_copies=*/false);
  auto whole = RenderProjectScene("bunny.json", 64, 48, RecursionMode::kAccumulate, 2, 7);
  ASSERT_TRUE(one.ok() && seven.ok() && whole.ok());
  EXPECT_EQ(one->stats.totals.forwards, 0u);
  EXPECT_GT(seven->stats.totals.forwards, 0u);
  EXPECT_EQ(whole->stats.totals.forwards, 0u) << "the whole scene is at every slot";
  // Every ray visits at least one slot unless its route is empty, and on
  // average far fewer than all seven.
  const double visits =
      static_cast<double>(seven->stats.totals.visits) / seven->stats.counters.TotalRays();
  EXPECT_LT(visits, 3.5);
}

TEST(Invariance, ThreadCountDoesNotChangeTheImage) {
  auto one = RenderProjectScene("spheres.json", 64, 48, RecursionMode::kAccumulate, 1);
  auto two = RenderProjectScene("spheres.json", 64, 48, RecursionMode::kAccumulate, 2);
  ASSERT_TRUE(one.ok() && two.ok());
  EXPECT_EQ(one->image.pixels, two->image.pixels);
}

TEST(Invariance, SameBoxTiesGoToTheFirstElement) {
  // 200 identical spheres, red first: every sphere pixel must be red-led.
  auto r = RenderProjectScene("stiff-samebox.json", 80, 60);
  ASSERT_TRUE(r.ok()) << r.status();
  const Vec3 centre = r->image.at(40, 30);
  EXPECT_GT(centre.x, 2 * centre.y);
  EXPECT_GT(centre.x, 2 * centre.z);
}

TEST(Sampling, HigherSppConvergesTowardsReference) {
  auto scene = LoadSceneFile(::treeray::testing::ScenePath("cornell.json"));
  ASSERT_TRUE(scene.ok());
  scene->image = {48, 48};
  auto render = [&](int spp) {
    Scene s = *scene;
    s.render.spp = spp;
    return RenderFrame(s, RenderOptions{});
  };
  auto ref = render(64), low = render(1), mid = render(16);
  ASSERT_TRUE(ref.ok() && low.ok() && mid.ok());
  const double e1 = CompareImages(low->image, ref->image)->rmse;
  const double e16 = CompareImages(mid->image, ref->image)->rmse;
  EXPECT_LT(e16, e1);
}

}  // namespace
}  // namespace treeray
