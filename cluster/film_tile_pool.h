// Where a film's tiles come from: tiles of films that are gone, kept for
// the next films up to a bound. A fresh tile's 64 pages fault in one by
// one as it is zeroed; with strips of 2^18 pixels every strip's films on
// a node and on the coordinator fault in anew, which cost embedded frames
// of about a million pixels 8-25 % of their whole-process time here
// (tests/bench/README.md). What the pool keeps is memory the next strip's
// films will use, so the strip's size counts it as free
// (NodeStatus.idle_film_bytes); what a slot's edits and copies may take
// is measured with the pool emptied (SlotHost::UsedBytes).
//
// Tiles are cut, eight at a time, from 2 MiB chunks mapped for transparent
// huge pages (common/huge_pages.h): a chunk faults in once, not 512 times,
// and contributions that land at scattered pixels miss the TLB less. The
// 1M mesh at N = 7, whose slots' films each span the image, spent 12 %
// less slot CPU so (tests/bench/README.md). A tile freed beyond the bound
// gives its pages back at once; its chunk is unmapped once all eight are.
#pragma once

#include <cstddef>
#include <cstdint>

namespace treeray {

class FilmTilePool {
 public:
  // Every tile has this many bytes (Film::kTileBytes).
  static constexpr size_t kTileBytes = size_t{4096} * 64;
  // Two strips' tiles (a node's film and the coordinator's, in one
  // process): 32 MiB at most.
  static constexpr size_t kKeepTiles = 128;
  // Tiles are cut from chunks of this many bytes (one huge page), in turn:
  // a process holds at most this much more than its tiles, the part of
  // the chunk being cut that no film took yet.
  static constexpr size_t kChunkBytes = size_t{2} << 20;

  // A tile's memory, not zeroed; throws std::bad_alloc as operator new does.
  static void* Acquire();
  // Gives back what Acquire returned: kept, or freed beyond kKeepTiles.
  static void Release(void* tile);
  // The bytes kept now, held by no film.
  static uint64_t IdleBytes();
  // Frees every tile kept, and the tiles of the chunk being cut that no
  // film took yet; returns the bytes it freed.
  static uint64_t Trim();
};

}  // namespace treeray
