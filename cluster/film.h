// A frame's pixel sums: order-independent exact sums (common/exact_sum.h)
// in tiles allocated when first touched, so a node pays only for the
// pixels its hits reach. Nodes keep one each; the coordinator adds them
// tile by tile into its own, which therefore does not depend on the
// layout or the order contributions arrived in.
#pragma once

#include <cstdint>
#include <memory>
#include <type_traits>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "cluster/film_tile_pool.h"
#include "cluster/packets.h"
#include "cluster/share_bytes.h"
#include "common/exact_sum.h"

namespace treeray {

static_assert(sizeof(ExactSum) <= kFilmBytesPerPixel, "a pixel's sums outgrew the memory model");
static_assert(std::is_trivially_destructible_v<ExactSum> && alignof(ExactSum) <= 64,
              "film tiles are pooled memory (cluster/film_tile_pool.h)");

class Film {
 public:
  static constexpr uint32_t kTilePixels = 4096;

  explicit Film(uint32_t pixels)
      : pixels_(pixels), tiles_((pixels + kTilePixels - 1) / kTilePixels) {}

  uint32_t pixels() const { return pixels_; }
  // Adds every contribution that can be summed exactly; an error names the
  // first that cannot (not finite, or beyond 2^66), which is left out.
  absl::Status AddAll(const std::vector<PixelContribution>& batch) {
    absl::Status st;
    absl::MutexLock lock(&mu_);
    for (const PixelContribution& c : batch) {
      if (!ExactSum::Summable(c.value)) {
        if (st.ok())
          st = absl::OutOfRangeError(absl::StrCat(
              "pixel ", c.pixel, ": a contribution of (", c.value.x, ", ", c.value.y, ", ",
              c.value.z, ") is not finite or beyond 2^66, which pixel sums cannot hold"));
        continue;
      }
      Tile(c.pixel / kTilePixels)[c.pixel % kTilePixels].Add(c.value);
    }
    return st;
  }
  // Adds raw sums for pixels [first, first + count), as sent by a node:
  // raw(i, c) is pixel first + i's channel c, read as it is added.
  template <typename F>
  void AddRawEach(uint32_t first, size_t count, F raw) {
    absl::MutexLock lock(&mu_);
    for (size_t i = 0; i < count; ++i) {
      const uint32_t p = first + static_cast<uint32_t>(i);
      ExactSum& sum = Tile(p / kTilePixels)[p % kTilePixels];
      for (int c = 0; c < 3; ++c) sum.AddRaw(c, raw(i, c));
    }
  }
  // Calls f(first_pixel, sums, count) for every allocated tile; not while
  // contributions are still being added.
  template <typename F>
  void ForEachTile(F f) const {
    for (size_t t = 0; t < tiles_.size(); ++t) {
      if (!tiles_[t]) continue;
      const uint32_t first = static_cast<uint32_t>(t) * kTilePixels;
      f(first, tiles_[t].get(), std::min<uint32_t>(kTilePixels, pixels_ - first));
    }
  }
  Vec3 Value(uint32_t pixel) const {
    const auto& tile = tiles_[pixel / kTilePixels];
    return tile ? tile[pixel % kTilePixels].Value() : Vec3(0);
  }

 private:
  static constexpr size_t kTileBytes = kTilePixels * sizeof(ExactSum);
  static_assert(kTileBytes == FilmTilePool::kTileBytes, "the pool's tiles are a film's");
  struct GiveBack {
    void operator()(ExactSum* sums) const { FilmTilePool::Release(sums); }
  };
  using TileMemory = std::unique_ptr<ExactSum[], GiveBack>;

  ExactSum* Tile(size_t t) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!tiles_[t]) {
      // ExactSum is trivially destructible: a tile given back needs no
      // destructor calls, and one taken is zeroed here.
      ExactSum* sums = static_cast<ExactSum*>(FilmTilePool::Acquire());
      std::uninitialized_value_construct_n(sums, kTilePixels);
      tiles_[t] = TileMemory(sums);
    }
    return tiles_[t].get();
  }

  const uint32_t pixels_;
  absl::Mutex mu_;
  std::vector<TileMemory> tiles_;
};

}  // namespace treeray
