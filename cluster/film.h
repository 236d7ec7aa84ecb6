// A frame's pixel sums: order-independent exact sums (common/exact_sum.h)
// in tiles made when first touched, sparse until they fill, so a node
// pays only for the pixels its hits reach. Nodes keep one each; the coordinator adds them
// tile by tile into its own, which therefore does not depend on the
// layout or the order contributions arrived in.
#pragma once

#include <algorithm>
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
  // A tile keeps only the sums of the pixels it was given, each found
  // through an index of its offsets, until it has this many; then it
  // turns dense. A slot of a cluster shades its hits wherever their
  // pixels are, so its film spans the image thinly: on the 1M mesh at
  // N = 63 dense tiles faulted in and zeroed 16 MB a slot and a frame,
  // a third of a slot's CPU there (tests/bench/README.md). A sparse tile
  // at its most takes 8 KiB + 64 KiB, under a dense one's 256 KiB, so
  // kFilmBytesPerPixel still bounds a film.
  static constexpr uint32_t kSparsePixels = kTilePixels / 4;

  explicit Film(uint32_t pixels)
      : pixels_(pixels), tiles_((pixels + kTilePixels - 1) / kTilePixels) {}

  // One tile that holds sums, as ForEachTile shows it.
  class TileView;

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
      At(c.pixel).Add(c.value);
    }
    return st;
  }
  // Adds raw sums for pixels first + offset(i), i < count, as sent by a
  // node: raw(i, c) is the i-th pixel's channel c, read as it is added.
  template <typename Offset, typename F>
  void AddRawEach(uint32_t first, size_t count, Offset offset, F raw) {
    absl::MutexLock lock(&mu_);
    for (size_t i = 0; i < count; ++i) {
      ExactSum& sum = At(first + offset(i));
      for (int c = 0; c < 3; ++c) sum.AddRaw(c, raw(i, c));
    }
  }
  // The same for pixels [first, first + count), one after another (a
  // node's dense tile): a tile that many reach turns dense at once.
  template <typename F>
  void AddRawRun(uint32_t first, size_t count, F raw) {
    absl::MutexLock lock(&mu_);
    for (size_t i = 0; i < count;) {
      const uint32_t p = first + static_cast<uint32_t>(i);
      const size_t in_tile = std::min<size_t>(count - i, kTilePixels - p % kTilePixels);
      TileSlot& t = tiles_[p / kTilePixels];
      if (!t.dense && in_tile > kSparsePixels) MakeDense(t);
      for (size_t j = 0; j < in_tile; ++j, ++i) {
        ExactSum& sum = At(first + static_cast<uint32_t>(i));
        for (int c = 0; c < 3; ++c) sum.AddRaw(c, raw(i, c));
      }
    }
  }
  // Calls f(const TileView&) for every tile that holds sums, in pixel
  // order; not while contributions are still being added.
  template <typename F>
  void ForEachTile(F f) const;
  // Calls f(pixel, sum) for every pixel a tile holds, in pixel order.
  template <typename F>
  void ForEachPixel(F f) const;
  Vec3 Value(uint32_t pixel) const {
    const TileSlot& t = tiles_[pixel / kTilePixels];
    const uint32_t offset = pixel % kTilePixels;
    if (t.dense) return t.dense[offset].Value();
    if (t.sparse && t.sparse->position[offset] != 0)
      return t.sparse->sums[t.sparse->position[offset] - 1].Value();
    return Vec3(0);
  }

 private:
  static constexpr size_t kTileBytes = kTilePixels * sizeof(ExactSum);
  static_assert(kTileBytes == FilmTilePool::kTileBytes, "the pool's tiles are a film's");
  static_assert(kSparsePixels < (1u << 16), "positions are 16 bits");
  struct GiveBack {
    void operator()(ExactSum* sums) const { FilmTilePool::Release(sums); }
  };
  using TileMemory = std::unique_ptr<ExactSum[], GiveBack>;
  struct Sparse {
    uint16_t position[kTilePixels] = {};  // 1 + the pixel's index in sums; 0: none
    std::vector<ExactSum> sums;
  };
  struct TileSlot {
    TileMemory dense;                // every pixel's sum, or null
    std::unique_ptr<Sparse> sparse;  // while not dense: the pixels given so far
  };

  ExactSum& At(uint32_t pixel) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    TileSlot& t = tiles_[pixel / kTilePixels];
    const uint32_t offset = pixel % kTilePixels;
    if (t.dense) return t.dense[offset];
    if (!t.sparse) {
      t.sparse = std::make_unique<Sparse>();
      t.sparse->sums.reserve(64);
    }
    Sparse& s = *t.sparse;
    if (s.position[offset] != 0) return s.sums[s.position[offset] - 1];
    if (s.sums.size() < kSparsePixels) {
      // Doubling from 64 reaches kSparsePixels exactly: no slack past it.
      s.sums.emplace_back();
      s.position[offset] = static_cast<uint16_t>(s.sums.size());
      return s.sums.back();
    }
    MakeDense(t);
    return t.dense[offset];
  }
  static void MakeDense(TileSlot& t) {
    // ExactSum is trivially destructible: a tile given back needs no
    // destructor calls, and one taken is zeroed here.
    ExactSum* sums = static_cast<ExactSum*>(FilmTilePool::Acquire());
    std::uninitialized_value_construct_n(sums, kTilePixels);
    t.dense = TileMemory(sums);
    if (t.sparse) {
      for (uint32_t i = 0; i < kTilePixels; ++i)
        if (t.sparse->position[i] != 0) sums[i] = t.sparse->sums[t.sparse->position[i] - 1];
      t.sparse.reset();
    }
  }

  const uint32_t pixels_;
  absl::Mutex mu_;
  // Written under mu_; read without it only once the adds are over (a
  // read beside an add could see a sparse tile freed as it turns dense).
  std::vector<TileSlot> tiles_;
};

class Film::TileView {
 public:
  uint32_t first() const { return first_; }    // the tile's first pixel
  uint32_t pixels() const { return pixels_; }  // the pixels it spans
  bool dense() const { return slot_.dense != nullptr; }
  // The pixels it holds sums for: all it spans when dense.
  uint32_t held() const {
    return dense() ? pixels_ : static_cast<uint32_t>(slot_.sparse->sums.size());
  }
  // Calls f(offset, sum) for each pixel held, in offset order (offset:
  // from first()).
  template <typename F>
  void ForEach(F f) const {
    if (dense()) {
      for (uint32_t i = 0; i < pixels_; ++i) f(i, slot_.dense[i]);
      return;
    }
    const Sparse& s = *slot_.sparse;
    for (uint32_t i = 0; i < pixels_; ++i)
      if (s.position[i] != 0) f(i, s.sums[s.position[i] - 1]);
  }

 private:
  friend class Film;
  TileView(uint32_t first, uint32_t pixels, const TileSlot& slot)
      : first_(first), pixels_(pixels), slot_(slot) {}
  uint32_t first_, pixels_;
  const TileSlot& slot_;
};

template <typename F>
void Film::ForEachTile(F f) const {
  for (size_t t = 0; t < tiles_.size(); ++t) {
    if (!tiles_[t].dense && !tiles_[t].sparse) continue;
    const uint32_t first = static_cast<uint32_t>(t) * kTilePixels;
    f(TileView(first, std::min<uint32_t>(kTilePixels, pixels_ - first), tiles_[t]));
  }
}

template <typename F>
void Film::ForEachPixel(F f) const {
  ForEachTile([&f](const TileView& tile) {
    tile.ForEach([&](uint32_t offset, const ExactSum& sum) { f(tile.first() + offset, sum); });
  });
}

}  // namespace treeray
