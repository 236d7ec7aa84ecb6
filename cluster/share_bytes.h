// What a slot's share costs in memory, per element: the model placement
// checks a node's --memory against, at every slot and at the coordinator.
#pragma once

#include <algorithm>
#include <cstdint>

namespace treeray {

// What a slot holds per element it keeps (its store, interval state and
// Embree BVH), measured on the 16.8M-triangle displaced mesh over 15
// daemons (tests/bench/run_scale_daemons.sh). Elements passing through a
// slot cost it only the window below.
inline constexpr uint64_t kKeptBytesPerElement = 320;

// What a frame's exact sums take per pixel where they are held
// (common/exact_sum.h: three 128-bit sums).
inline constexpr uint64_t kFilmBytesPerPixel = 64;

// What a slot may hold in flight while a placement streams through it
// (the batches coming in and going on to its children): 64 MiB, or an
// eighth of its memory if that is less. Its share gets the rest.
inline constexpr uint64_t PlacementWindowBytes(uint64_t memory) {
  return std::min<uint64_t>(uint64_t{64} << 20, memory / 8);
}

}  // namespace treeray
