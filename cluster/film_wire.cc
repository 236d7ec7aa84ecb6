#include "cluster/film_wire.h"

#include <algorithm>

#include "absl/numeric/int128.h"
#include "absl/strings/str_cat.h"

namespace treeray {

void ToWire(const Film::TileView& tile, wire::FilmTile& out) {
  out.set_first_pixel(tile.first());
  const int held = static_cast<int>(tile.held());
  out.mutable_hi()->Reserve(out.hi_size() + 3 * held);
  out.mutable_lo()->Reserve(out.lo_size() + 3 * held);
  if (!tile.dense()) out.mutable_offsets()->Reserve(held);
  tile.ForEach([&](uint32_t offset, const ExactSum& sum) {
    if (!tile.dense()) out.add_offsets(offset);
    for (int ch = 0; ch < 3; ++ch) {
      const absl::int128 v = sum.raw(ch);
      out.add_hi(absl::Int128High64(v));
      out.add_lo(absl::Int128Low64(v));
    }
  });
}

absl::Status AddFromWire(const wire::FilmTile& t, uint64_t pixels, Film& film) {
  pixels = std::min<uint64_t>(pixels, film.pixels());
  const size_t count = static_cast<size_t>(t.hi_size()) / 3;
  if (t.hi_size() != t.lo_size() || t.hi_size() % 3 != 0)
    return absl::InternalError(absl::StrCat("a film tile at pixel ", t.first_pixel(), " with ",
                                            t.hi_size(), " high and ", t.lo_size(),
                                            " low words, not three of each a pixel"));
  const int64_t* hi = t.hi().data();
  const uint64_t* lo = t.lo().data();
  auto raw = [hi, lo](size_t i, int c) { return absl::MakeInt128(hi[3 * i + c], lo[3 * i + c]); };
  if (t.offsets_size() == 0) {
    if (t.first_pixel() + count > pixels)
      return absl::InternalError(absl::StrCat("a film tile of ", count, " pixels at pixel ",
                                              t.first_pixel(), " outside the image's ", pixels));
    // Straight into the film: a tile's sums copied out first cost a fresh
    // quarter-megabyte allocation (and its page faults) per tile.
    film.AddRawRun(t.first_pixel(), count, raw);
    return absl::OkStatus();
  }
  if (static_cast<size_t>(t.offsets_size()) != count)
    return absl::InternalError(absl::StrCat("a film tile at pixel ", t.first_pixel(), " with ",
                                            t.offsets_size(), " offsets for ", count, " pixels"));
  for (int i = 1; i < t.offsets_size(); ++i)
    if (t.offsets(i) <= t.offsets(i - 1))
      return absl::InternalError(absl::StrCat("a film tile at pixel ", t.first_pixel(),
                                              ": its offsets do not ascend at ", i));
  if (uint64_t{t.first_pixel()} + t.offsets(t.offsets_size() - 1) >= pixels)
    return absl::InternalError(absl::StrCat(
        "a film tile's pixel ", uint64_t{t.first_pixel()} + t.offsets(t.offsets_size() - 1),
        " outside the image's ", pixels));
  const uint32_t* offsets = t.offsets().data();
  film.AddRawEach(
      t.first_pixel(), count, [offsets](size_t i) { return offsets[i]; }, raw);
  return absl::OkStatus();
}

}  // namespace treeray
