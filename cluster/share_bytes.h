// What a slot's share costs in memory, per element: the model placement
// checks a node's --memory against, at every slot and at the coordinator.
#pragma once

#include <algorithm>
#include <cstdint>

namespace treeray {

// What a slot holds per element it keeps (its store, Embree's covers and
// BVH, the balancing's candidates while it settles): on the 16.8M-triangle
// displaced mesh over 15 daemons (tests/bench/run_scale_daemons.sh) each
// slot's peak over its idle came to 147-172 bytes per element kept, the
// root's window included; 320 while every slot kept an interval state
// per element. Elements passing through a slot cost it only the window
// below. Triangles cut into several covers (slivers, huge ones near the
// camera) cost more than this counts.
inline constexpr uint64_t kKeptBytesPerElement = 180;

// What a slot's interval state takes per element at the peak of its
// filling (an edit at the slot fills it; placement keeps only a hull):
// the list it is filled from (56 B), the boxes by id in a hash map (74 B
// at its load), the ends sorted for the two ordered sets (32 B) and those
// sets (36 B), 198 B, and 10 B more for malloc's rounding of the many
// small blocks. The filled state keeps some 110 B; counting only that
// (128 B) let a capped daemon take an edit with 0.4 MB to spare and go
// 6.7 MB past its --memory while filling 100k elements.
inline constexpr uint64_t kStateBytesPerElement = 208;

// What a frame's exact sums take per pixel where they are held
// (common/exact_sum.h: three 128-bit sums).
inline constexpr uint64_t kFilmBytesPerPixel = 64;

// What a slot may hold in flight while a placement streams through it
// (the batches coming in and going on to its children): 64 MiB, or an
// eighth of its memory if that is less. Its share gets the rest.
inline constexpr uint64_t PlacementWindowBytes(uint64_t memory) {
  return std::min<uint64_t>(uint64_t{64} << 20, memory / 8);
}

// What a slot takes whatever its share: its threads' stacks, its streams'
// buffers, Embree's device. Measured as the peak over the idle of each of
// seven daemons placing and rendering three spheres at 16 x 16: 2.2-3.2 MB.
inline constexpr uint64_t kSlotFixedBytes = uint64_t{4} << 20;

// What a node's share may take of its --memory: the rest less the window
// and the fixed part. A memory that leaves nothing leaves 1 byte, so that
// any element is refused rather than the limit read as "none".
inline constexpr uint64_t ShareRoomBytes(uint64_t memory) {
  const uint64_t other = PlacementWindowBytes(memory) + kSlotFixedBytes;
  return memory > other ? memory - other : 1;
}

}  // namespace treeray
