// Progressive frames (`--passes`): spp in K passes over the samples, the
// image after each; the last equals the one-pass frame bit for bit in
// every layout and mode, since each sample is a function of its pixel and
// index and the pixel sums are exact.
#include <gtest/gtest.h>

#include "absl/strings/str_cat.h"
#include "common/scene_loader.h"
#include "coordinator/embedded_cluster.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScenePath;

struct Layout {
  const char* scene;
  int nodes;
  RecursionMode mode;
};

class ProgressiveTest : public ::testing::TestWithParam<Layout> {};

Scene Small(const char* name) {
  auto scene = LoadSceneFile(ScenePath(name));
  EXPECT_TRUE(scene.ok()) << scene.status();
  scene->image = {40, 30};
  scene->render.spp = 5;  // passes of unequal sizes
  return *std::move(scene);
}

RenderOptions OptionsFor(const Layout& l) {
  RenderOptions o;
  o.nodes = l.nodes;
  o.threads = 2;
  o.mode = l.mode;
  return o;
}

TEST_P(ProgressiveTest, LastPassIsTheOnePassFrameBitForBit) {
  const Layout l = GetParam();
  RenderOptions o = OptionsFor(l);
  auto one = RenderFrame(Small(l.scene), o);
  ASSERT_TRUE(one.ok()) << one.status();
  for (int passes : {2, 3, 5}) {
    std::vector<PassImage> seen;
    std::vector<Image> images;
    o.passes = passes;
    o.on_pass = [&](const PassImage& p) {
      seen.push_back(p);
      images.push_back(*p.image);
    };
    auto progressive = RenderFrame(Small(l.scene), o);
    ASSERT_TRUE(progressive.ok()) << progressive.status();
    ASSERT_EQ(seen.size(), static_cast<size_t>(passes));
    for (int k = 0; k < passes; ++k) {
      EXPECT_EQ(seen[k].pass, k + 1);
      EXPECT_EQ(seen[k].passes, passes);
      EXPECT_EQ(seen[k].samples, 5 * (k + 1) / passes);
      EXPECT_EQ(seen[k].spp, 5);
    }
    EXPECT_EQ(progressive->image.pixels, one->image.pixels) << passes << " passes";
    EXPECT_EQ(images.back().pixels, one->image.pixels) << passes << " passes";
    EXPECT_EQ(progressive->stats.counters.TotalRays(), one->stats.counters.TotalRays())
        << passes << " passes";
    EXPECT_EQ(progressive->stats.passes, passes);
    // The passes before differ: fewer samples.
    EXPECT_NE(images.front().pixels, one->image.pixels) << passes << " passes";
  }
}

// In tiles: each pass in strips of rows, run one after another; a tile's
// pixels are final for the pass when it ends (at one pass, the final
// image's), so the frame fills in during the frame, and the whole is the
// one-pass frame's bit for bit.
TEST_P(ProgressiveTest, TilesFillTheFrameInAndEndInTheOnePassFrame) {
  const Layout l = GetParam();
  RenderOptions o = OptionsFor(l);
  auto one = RenderFrame(Small(l.scene), o);
  ASSERT_TRUE(one.ok()) << one.status();
  const uint32_t pixels = 40 * 30;
  for (const auto& [passes, tiles] : {std::pair{1, 4}, std::pair{2, 7}}) {
    SCOPED_TRACE(absl::StrCat(passes, " passes, ", tiles, " tiles"));
    std::vector<PassImage> seen;
    int pass_ends = 0;
    o.passes = passes;
    o.tiles = tiles;
    o.on_pass = [&](const PassImage&) { ++pass_ends; };
    o.on_tile = [&](const PassImage& p) {
      seen.push_back(p);
      if (p.pass != passes) return;
      // The last pass: the tile's pixels are final.
      for (uint32_t i = p.first_pixel; i < p.first_pixel + p.pixel_count; ++i)
        ASSERT_EQ(p.image->pixels[i], one->image.pixels[i])
            << "pixel " << i << " after tile " << p.tile;
    };
    auto tiled = RenderFrame(Small(l.scene), o);
    ASSERT_TRUE(tiled.ok()) << tiled.status();
    EXPECT_EQ(tiled->image.pixels, one->image.pixels);
    EXPECT_EQ(pass_ends, passes);
    ASSERT_EQ(seen.size(), static_cast<size_t>(passes * tiles));
    // Each pass's tiles cover every pixel once, in order.
    for (int k = 0; k < passes; ++k) {
      uint32_t next = 0;
      for (int t = 0; t < tiles; ++t) {
        const PassImage& p = seen[k * tiles + t];
        EXPECT_EQ(p.pass, k + 1);
        EXPECT_EQ(p.tile, t + 1);
        EXPECT_EQ(p.first_pixel, next);
        next += p.pixel_count;
      }
      EXPECT_EQ(next, pixels);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Layouts, ProgressiveTest,
                         ::testing::Values(Layout{"cornell.json", 1, RecursionMode::kAccumulate},
                                           Layout{"cornell.json", 7, RecursionMode::kAccumulate},
                                           Layout{"stiff-glass.json", 7, RecursionMode::kReturn}),
                         [](const auto& info) {
                           return absl::StrCat(info.index, "_nodes", info.param.nodes,
                                               info.param.mode == RecursionMode::kReturn
                                                   ? "_return"
                                                   : "_accumulate");
                         });

// Rows that stream (FrameRequest::on_rows): a frame larger than a strip is
// traced strip by strip, its rows reach the callback in order, and they
// are the whole frame's bit for bit, with its counts; no whole image is
// kept in the result.
TEST_P(ProgressiveTest, StreamedRowsAreTheWholeFrameBitForBit) {
  const Layout l = GetParam();
  auto scene = [&] {
    Scene s = Small(l.scene);
    s.image = {700, 400};  // 280,000 pixels: two strips of 374 and 26 rows
    s.render.spp = 1;
    return s;
  };
  RenderOptions o = OptionsFor(l);
  auto whole = RenderFrame(scene(), o);
  ASSERT_TRUE(whole.ok()) << whole.status();
  std::vector<Vec3> rows;
  std::vector<int> firsts;
  o.on_rows = [&](const ImageRows& r) {
    EXPECT_EQ(r.width, 700);
    EXPECT_EQ(r.height, 400);
    EXPECT_EQ(r.first_row * 700, static_cast<int>(rows.size()));
    firsts.push_back(r.first_row);
    rows.insert(rows.end(), r.pixels, r.pixels + static_cast<size_t>(r.rows) * r.width);
    return absl::OkStatus();
  };
  auto streamed = RenderFrame(scene(), o);
  ASSERT_TRUE(streamed.ok()) << streamed.status();
  EXPECT_EQ(firsts, (std::vector<int>{0, static_cast<int>(kStripPixels / 700)}));
  EXPECT_EQ(rows, whole->image.pixels);
  EXPECT_TRUE(streamed->image.pixels.empty());
  EXPECT_EQ(streamed->image.width, 700);
  EXPECT_EQ(streamed->stats.counters.TotalRays(), whole->stats.counters.TotalRays());
  // A callback's error ends the frame with it.
  o.on_rows = [](const ImageRows&) { return absl::DataLossError("disk full"); };
  auto failed = RenderFrame(scene(), o);
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kDataLoss) << failed.status();
}

TEST(Progressive, MoreTilesThanPixelsIsBadInput) {
  RenderOptions o;
  o.tiles = 40 * 30 + 1;
  auto r = RenderFrame(Small("cornell.json"), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("tiles: 1201 is not between 1 and the frame's 1200 pixels"),
            std::string::npos)
      << r.status();
}

TEST(Progressive, MorePassesThanSamplesIsBadInput) {
  RenderOptions o;
  o.passes = 6;
  auto r = RenderFrame(Small("cornell.json"), o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(
      r.status().message().find("passes: 6 is not between 1 and the frame's 5 samples per pixel"),
      std::string::npos)
      << r.status();
}

}  // namespace
}  // namespace treeray
