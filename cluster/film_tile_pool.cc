#include "cluster/film_tile_pool.h"

#include <sanitizer/asan_interface.h>  // its macros are no-ops without ASan

#include <new>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"

namespace treeray {
namespace {

constexpr std::align_val_t kAlign{64};

struct Kept {
  absl::Mutex mu;
  std::vector<void*> tiles ABSL_GUARDED_BY(mu);
};

Kept& kept() {
  static Kept* k = new Kept();  // never destroyed: films may outlive static teardown
  return *k;
}

}  // namespace

void* FilmTilePool::Acquire() {
  Kept& k = kept();
  {
    absl::MutexLock lock(&k.mu);
    if (!k.tiles.empty()) {
      void* tile = k.tiles.back();
      k.tiles.pop_back();
      ASAN_UNPOISON_MEMORY_REGION(tile, kTileBytes);
      return tile;
    }
  }
  return ::operator new(kTileBytes, kAlign);
}

void FilmTilePool::Release(void* tile) {
  if (tile == nullptr) return;
  Kept& k = kept();
  {
    absl::MutexLock lock(&k.mu);
    if (k.tiles.size() < kKeepTiles) {
      // Poisoned while kept: a film's tile read after the film is gone is
      // still reported as a use after free.
      ASAN_POISON_MEMORY_REGION(tile, kTileBytes);
      k.tiles.push_back(tile);
      return;
    }
  }
  ::operator delete(tile, kAlign);
}

uint64_t FilmTilePool::IdleBytes() {
  Kept& k = kept();
  absl::MutexLock lock(&k.mu);
  return uint64_t{k.tiles.size()} * kTileBytes;
}

uint64_t FilmTilePool::Trim() {
  std::vector<void*> tiles;
  {
    Kept& k = kept();
    absl::MutexLock lock(&k.mu);
    tiles.swap(k.tiles);
  }
  for (void* tile : tiles) {
    ASAN_UNPOISON_MEMORY_REGION(tile, kTileBytes);
    ::operator delete(tile, kAlign);
  }
  return uint64_t{tiles.size()} * kTileBytes;
}

}  // namespace treeray
