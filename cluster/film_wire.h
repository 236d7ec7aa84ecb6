// A film's tile on the wire (wire::FilmTile): each pixel's three exact sums
// as the high and low 64 bits of their 128-bit fixed-point values, so that
// the coordinator adds the nodes' films exactly.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "cluster/film.h"
#include "common/exact_sum.h"
#include "proto/cluster.pb.h"

namespace treeray {

// Pixels [first_pixel, first_pixel + count) of a film, `sums` theirs.
void ToWire(uint32_t first_pixel, const ExactSum* sums, uint32_t count, wire::FilmTile& out);
// A tile's sums into `film`; fails, adding nothing, when the tile is
// malformed or lies outside pixels [0, pixels).
absl::Status AddFromWire(const wire::FilmTile& tile, uint64_t pixels, Film& film);

}  // namespace treeray
