#include "cluster/film_wire.h"

#include "absl/numeric/int128.h"

namespace treeray {

void ToWire(uint32_t first_pixel, const ExactSum* sums, uint32_t count, wire::FilmTile& out) {
  out.set_first_pixel(first_pixel);
  out.mutable_hi()->Reserve(out.hi_size() + 3 * static_cast<int>(count));
  out.mutable_lo()->Reserve(out.lo_size() + 3 * static_cast<int>(count));
  for (uint32_t i = 0; i < count; ++i)
    for (int ch = 0; ch < 3; ++ch) {
      const absl::int128 v = sums[i].raw(ch);
      out.add_hi(absl::Int128High64(v));
      out.add_lo(absl::Int128Low64(v));
    }
}

absl::Status AddFromWire(const wire::FilmTile& t, uint64_t pixels, Film& film) {
  const size_t count = static_cast<size_t>(t.hi_size()) / 3;
  if (t.hi_size() != t.lo_size() || t.hi_size() % 3 != 0 || t.first_pixel() + count > pixels)
    return absl::InternalError("a film tile outside the image");
  // Straight into the film: a tile's sums copied out first cost a fresh
  // quarter-megabyte allocation (and its page faults) per tile.
  const int64_t* hi = t.hi().data();
  const uint64_t* lo = t.lo().data();
  film.AddRawEach(t.first_pixel(), count, [hi, lo](size_t i, int c) {
    return absl::MakeInt128(hi[3 * i + c], lo[3 * i + c]);
  });
  return absl::OkStatus();
}

}  // namespace treeray
