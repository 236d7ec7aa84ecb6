// A film's tile on the wire (wire::FilmTile): each pixel's three exact sums
// as the high and low 64 bits of their 128-bit fixed-point values, so that
// the coordinator adds the nodes' films exactly. A sparse tile goes as
// the pixels it holds, with their offsets.
#pragma once

#include <cstdint>

#include "absl/status/status.h"
#include "cluster/film.h"
#include "common/exact_sum.h"
#include "proto/cluster.pb.h"

namespace treeray {

// The pixels `tile` holds: all it spans when dense, with offsets when not.
void ToWire(const Film::TileView& tile, wire::FilmTile& out);
// A tile's sums into `film`; fails, adding nothing, when the tile is
// malformed or lies outside pixels [0, pixels).
absl::Status AddFromWire(const wire::FilmTile& tile, uint64_t pixels, Film& film);

}  // namespace treeray
