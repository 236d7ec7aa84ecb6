// A frame's pixel sums (cluster/film.h) and their tiles on the wire
// (cluster/film_wire.h): sparse tiles hold what dense ones would, a node's
// film sent and added gives the same sums, and tiles no correct node sends
// are refused whole.
#include "cluster/film.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <vector>

#include "absl/strings/match.h"
#include "cluster/film_tile_pool.h"
#include "cluster/film_wire.h"

namespace treeray {
namespace {

constexpr uint32_t kTile = Film::kTilePixels;

// Contributions of `v` that leave tiles [first, first + tiles) dense: one
// pixel more than a sparse tile holds, from each tile's pixel `from` on.
std::vector<PixelContribution> DenseTiles(uint32_t first, uint32_t tiles, Vec3 v,
                                          uint32_t from = 0) {
  std::vector<PixelContribution> out;
  for (uint32_t t = first; t < first + tiles; ++t)
    for (uint32_t i = 0; i <= Film::kSparsePixels; ++i) out.push_back({t * kTile + from + i, v});
  return out;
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

// A film's dense tiles come from those of films that are gone (the pool
// keeps their pages from faulting in anew): a reused tile starts at zero
// in every pixel, and the pool keeps no more than its bound.
TEST(Film, ReusedTilesStartAtZeroAndThePoolKeepsItsBound) {
  constexpr uint64_t kMost = FilmTilePool::kKeepTiles * FilmTilePool::kTileBytes;
  const uint64_t idle_before = FilmTilePool::IdleBytes();
  {
    Film dirty(4 * kTile);
    std::vector<PixelContribution> all;
    for (uint32_t p = 0; p < 4 * kTile; ++p) all.push_back({p, Vec3(0.5, -0.25, 3)});
    ASSERT_TRUE(dirty.AddAll(all).ok());
    EXPECT_EQ(dirty.Value(kTile + 7), Vec3(0.5, -0.25, 3));
  }
  // Its 4 tiles, taken first from those kept before it.
  EXPECT_EQ(FilmTilePool::IdleBytes(), std::max(idle_before, 4 * FilmTilePool::kTileBytes));
  Film clean(4 * kTile);
  ASSERT_TRUE(clean.AddAll(DenseTiles(0, 4, Vec3(0))).ok());
  for (uint32_t p = 0; p < 4 * kTile; ++p) ASSERT_EQ(clean.Value(p), Vec3(0)) << "pixel " << p;
  {
    const uint32_t tiles = FilmTilePool::kKeepTiles + 10;
    Film big(tiles * kTile);
    ASSERT_TRUE(big.AddAll(DenseTiles(0, tiles, Vec3(1))).ok());
  }
  EXPECT_EQ(FilmTilePool::IdleBytes(), kMost);
  // What a node's edits and copies are measured against frees them all,
  // and the rest of the 2 MiB chunk tiles are being cut from.
  const uint64_t trimmed = FilmTilePool::Trim();
  EXPECT_GE(trimmed, kMost);
  EXPECT_LT(trimmed, kMost + (uint64_t{2} << 20));
  EXPECT_EQ(trimmed % FilmTilePool::kTileBytes, 0u);
  EXPECT_EQ(FilmTilePool::IdleBytes(), 0u);
  // Tiles cut after a trim start at zero too, and a film that outlives
  // the chunks its neighbours' tiles came from keeps its sums.
  {
    Film keeps(2 * kTile);
    ASSERT_TRUE(keeps.AddAll(DenseTiles(0, 2, Vec3(0))).ok());
    ASSERT_TRUE(keeps.AddAll({{5, Vec3(2)}, {kTile + 5, Vec3(3)}}).ok());
    {
      const uint32_t tiles = FilmTilePool::kKeepTiles + 20;
      Film gone(tiles * kTile);
      ASSERT_TRUE(gone.AddAll(DenseTiles(0, tiles, Vec3(1), 1)).ok());
      for (uint32_t t = 0; t < tiles; ++t) ASSERT_EQ(gone.Value(t * kTile), Vec3(0));
    }
    FilmTilePool::Trim();
    EXPECT_EQ(keeps.Value(5), Vec3(2));
    EXPECT_EQ(keeps.Value(kTile + 5), Vec3(3));
    EXPECT_EQ(keeps.Value(6), Vec3(0));
  }
  FilmTilePool::Trim();
}

// Tiles that a slot reaches here and there stay sparse; one that fills
// turns dense keeping its sums; either way every pixel reads as the exact
// sum of what it was given, whatever the order.
TEST(Film, SparseTilesHoldWhatDenseOnesWouldAndTurnDenseKeepingTheirSums) {
  std::mt19937 rng(7);
  // Tile 0: a few pixels; tile 1: exactly as many as a sparse tile holds;
  // tile 2: one more; tile 3: none; tile 4 (partial): a few.
  const uint32_t pixels = 4 * kTile + 100;
  std::vector<uint32_t> counts = {10, Film::kSparsePixels, Film::kSparsePixels + 1, 0, 7};
  std::vector<PixelContribution> all;
  for (uint32_t t = 0; t < counts.size(); ++t) {
    std::vector<uint32_t> chosen;
    const uint32_t span = std::min(kTile, pixels - t * kTile);
    for (uint32_t i = 0; i < span; ++i) chosen.push_back(t * kTile + i);
    std::shuffle(chosen.begin(), chosen.end(), rng);
    chosen.resize(counts[t]);
    for (uint32_t p : chosen)
      for (int k = 0; k < 3; ++k)  // each pixel given three times
        all.push_back({p, Vec3(std::ldexp(static_cast<double>(rng() % 1000), -7), -0.5, k)});
  }
  std::shuffle(all.begin(), all.end(), rng);
  std::map<uint32_t, ExactSum> want;
  for (const PixelContribution& c : all) want[c.pixel].Add(c.value);
  Film film(pixels);
  for (size_t i = 0; i < all.size(); i += 333)  // in batches, as a worker flushes them
    ASSERT_TRUE(film.AddAll({all.begin() + i, all.begin() + std::min(all.size(), i + 333)}).ok());
  for (uint32_t p = 0; p < pixels; ++p) {
    const auto it = want.find(p);
    ASSERT_EQ(film.Value(p), it == want.end() ? Vec3(0) : it->second.Value()) << "pixel " << p;
  }
  std::vector<std::pair<uint32_t, bool>> tiles;  // first pixel, dense
  uint64_t held = 0;
  film.ForEachTile([&](const Film::TileView& t) {
    tiles.push_back({t.first(), t.dense()});
    held += t.held();
  });
  const std::vector<std::pair<uint32_t, bool>> expected = {
      {0, false}, {kTile, false}, {2 * kTile, true}, {4 * kTile, false}};
  EXPECT_EQ(tiles, expected);
  EXPECT_EQ(held, 10 + Film::kSparsePixels + kTile + 7);
  std::vector<uint32_t> seen, held_pixels;
  film.ForEachPixel([&](uint32_t p, const ExactSum&) { seen.push_back(p); });
  for (const auto& [p, sum] : want)
    if (p / kTile != 2) held_pixels.push_back(p);
  for (uint32_t p = 2 * kTile; p < 3 * kTile; ++p) held_pixels.push_back(p);  // dense: all
  std::sort(held_pixels.begin(), held_pixels.end());
  EXPECT_EQ(seen, held_pixels) << "each pixel held once, in order";
}

// A node's film through the wire into the coordinator's: sparse tiles go
// as their pixels with offsets, dense ones whole, and the sums arrive the
// same bits.
TEST(FilmWire, ANodesFilmSentAndAddedGivesTheSameSums) {
  const uint32_t pixels = 3 * kTile;
  Film node(pixels);
  std::vector<PixelContribution> sparse = {
      {5, Vec3(0.25, 1, 2)}, {17, Vec3(-3, 0.125, 1e-9)}, {2 * kTile + 4000, Vec3(7)}};
  ASSERT_TRUE(node.AddAll(sparse).ok());
  ASSERT_TRUE(node.AddAll(DenseTiles(1, 1, Vec3(0.5, 0, -1), 3)).ok());
  Film coordinator(pixels);
  ASSERT_TRUE(coordinator.AddAll({{5, Vec3(1)}}).ok());  // another node's
  std::vector<int> offsets_sent;
  node.ForEachTile([&](const Film::TileView& t) {
    wire::FilmTile w;
    ToWire(t, w);
    EXPECT_EQ(w.hi_size(), 3 * static_cast<int>(t.held()));
    offsets_sent.push_back(w.offsets_size());
    ASSERT_TRUE(AddFromWire(w, pixels, coordinator).ok());
  });
  EXPECT_EQ(offsets_sent, (std::vector<int>{2, 0, 1}));
  // The node's dense tile made the coordinator's dense at once; the
  // others stay sparse there too.
  std::vector<bool> dense;
  coordinator.ForEachTile([&](const Film::TileView& t) { dense.push_back(t.dense()); });
  EXPECT_EQ(dense, (std::vector<bool>{false, true, false}));
  ExactSum five;
  five.Add(Vec3(1));
  five.Add(Vec3(0.25, 1, 2));
  EXPECT_EQ(coordinator.Value(5), five.Value());
  EXPECT_EQ(coordinator.Value(17), node.Value(17));
  EXPECT_EQ(coordinator.Value(kTile + 3), Vec3(0.5, 0, -1));
  EXPECT_EQ(coordinator.Value(kTile + 2), Vec3(0));
  EXPECT_EQ(coordinator.Value(2 * kTile + 4000), Vec3(7));
}

// Tiles no correct node sends fail, naming what is wrong, and add nothing.
TEST(FilmWire, MalformedTilesAreRefusedWhole) {
  const uint32_t pixels = 2 * kTile;
  auto tile = [](uint32_t first, std::vector<uint32_t> offsets, int values) {
    wire::FilmTile t;
    t.set_first_pixel(first);
    for (uint32_t o : offsets) t.add_offsets(o);
    for (int i = 0; i < values; ++i) {
      t.add_hi(0);
      t.add_lo(uint64_t{1} << 60);  // 1.0 in every channel
    }
    return t;
  };
  struct Case {
    wire::FilmTile t;
    const char* says;
  };
  std::vector<Case> cases = {
      {tile(0, {1, 1}, 6), "do not ascend"},
      {tile(0, {9, 3}, 6), "do not ascend"},
      {tile(0, {1, 2, 0}, 9), "do not ascend at 2"},
      {tile(kTile, {0, kTile}, 6), "outside the image"},
      {tile(0, {1, 2}, 3), "offsets for 1 pixels"},
      {tile(pixels - 1, {}, 6), "outside the image"},
      {tile(0, {}, 4), "three of each"},
  };
  wire::FilmTile uneven = tile(0, {}, 3);
  uneven.add_hi(0);
  cases.push_back({uneven, "three of each"});
  Film film(pixels);
  for (const Case& c : cases) {
    const absl::Status st = AddFromWire(c.t, pixels, film);
    EXPECT_EQ(st.code(), absl::StatusCode::kInternal) << c.says;
    EXPECT_TRUE(absl::StrContains(st.message(), c.says)) << st << " lacks " << c.says;
  }
  bool any = false;
  film.ForEachTile([&](const Film::TileView&) { any = true; });
  EXPECT_FALSE(any) << "a refused tile added something";
  ASSERT_TRUE(AddFromWire(tile(kTile, {0, kTile - 1}, 6), pixels, film).ok());
  EXPECT_EQ(film.Value(2 * kTile - 1), Vec3(1));
  // Offsets may reach past the tile they start in.
  ASSERT_TRUE(AddFromWire(tile(0, {3, kTile + 5}, 6), pixels, film).ok());
  EXPECT_EQ(film.Value(3), Vec3(1));
  EXPECT_EQ(film.Value(kTile + 5), Vec3(1));
  // A film smaller than the image it is told of takes nothing beyond itself.
  Film small(kTile);
  EXPECT_FALSE(AddFromWire(tile(0, {kTile}, 3), pixels, small).ok());
  EXPECT_FALSE(AddFromWire(tile(kTile - 1, {}, 6), pixels, small).ok());
}

}  // namespace
}  // namespace treeray
