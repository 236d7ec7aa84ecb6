#include "cluster/film_tile_pool.h"

#include <sanitizer/asan_interface.h>  // its macros are no-ops without ASan
#include <sys/mman.h>

#include <cstdint>
#include <new>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_map.h"
#include "absl/synchronization/mutex.h"
#include "common/huge_pages.h"

namespace treeray {
namespace {

constexpr std::align_val_t kAlign{64};
constexpr size_t kChunkBytes = FilmTilePool::kChunkBytes;
constexpr int kTilesPerChunk = static_cast<int>(kChunkBytes / FilmTilePool::kTileBytes);
static_assert(kChunkBytes % FilmTilePool::kTileBytes == 0);

uintptr_t ChunkOf(const void* tile) {
  return reinterpret_cast<uintptr_t>(tile) / kChunkBytes * kChunkBytes;
}

struct Pool {
  absl::Mutex mu;
  std::vector<void*> kept ABSL_GUARDED_BY(mu);
  // The chunk tiles are cut from, and where its next tile begins; the
  // chunk's tiles past `next` are mapped but handed out to no film yet.
  char* next ABSL_GUARDED_BY(mu) = nullptr;
  int left ABSL_GUARDED_BY(mu) = 0;
  // Per chunk, its tiles not yet given back to the system: handed out,
  // kept, or not handed out yet.
  absl::flat_hash_map<uintptr_t, int> live ABSL_GUARDED_BY(mu);

  // Gives one tile's memory back: the whole chunk once none of its tiles
  // is live, else the tile's pages (the address is then never used again).
  void Free(void* tile) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu) {
    auto it = live.find(ChunkOf(tile));
    if (it == live.end()) {  // from operator new: no chunk could be mapped
      ::operator delete(tile, kAlign);
      return;
    }
    if (--it->second == 0) {
      void* chunk = reinterpret_cast<void*>(it->first);
      live.erase(it);
      ASAN_UNPOISON_MEMORY_REGION(chunk, kChunkBytes);  // the range may be mapped again
      munmap(chunk, kChunkBytes);
      return;
    }
    // Out of huge pages first: else khugepaged may fill the chunk's freed
    // tiles again to make it one huge page, while a kept tile holds it.
    (void)madvise(tile, FilmTilePool::kTileBytes, MADV_NOHUGEPAGE);
    (void)madvise(tile, FilmTilePool::kTileBytes, MADV_DONTNEED);
    ASAN_POISON_MEMORY_REGION(tile, FilmTilePool::kTileBytes);  // a film's tile read after it went
  }
  // The current chunk's tiles not handed out, given back.
  void DropChunk() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu) {
    for (; left > 0; --left, next += FilmTilePool::kTileBytes) Free(next);
    next = nullptr;
  }
};

Pool& pool() {
  static Pool* p = new Pool();  // never destroyed: films may outlive static teardown
  return *p;
}

}  // namespace

void* FilmTilePool::Acquire() {
  Pool& p = pool();
  absl::MutexLock lock(&p.mu);
  if (!p.kept.empty()) {
    void* tile = p.kept.back();
    p.kept.pop_back();
    ASAN_UNPOISON_MEMORY_REGION(tile, kTileBytes);
    return tile;
  }
  if (p.left == 0) {
    void* chunk = MapHuge(kChunkBytes);
    if (chunk == nullptr) return ::operator new(kTileBytes, kAlign);
    // Counted before a tile is cut: Free tells chunk tiles by their count.
    try {
      p.live[ChunkOf(chunk)] = kTilesPerChunk;
    } catch (...) {
      munmap(chunk, kChunkBytes);
      throw;
    }
    p.next = static_cast<char*>(chunk);
    p.left = kTilesPerChunk;
  }
  void* tile = p.next;
  p.next += kTileBytes;
  --p.left;
  return tile;
}

void FilmTilePool::Release(void* tile) {
  if (tile == nullptr) return;
  Pool& p = pool();
  absl::MutexLock lock(&p.mu);
  if (p.kept.size() < kKeepTiles) {
    // Poisoned while kept: a film's tile read after the film is gone is
    // still reported as a use after free.
    ASAN_POISON_MEMORY_REGION(tile, kTileBytes);
    p.kept.push_back(tile);
    return;
  }
  p.Free(tile);
}

uint64_t FilmTilePool::IdleBytes() {
  Pool& p = pool();
  absl::MutexLock lock(&p.mu);
  return uint64_t{p.kept.size()} * kTileBytes;
}

uint64_t FilmTilePool::Trim() {
  Pool& p = pool();
  absl::MutexLock lock(&p.mu);
  const uint64_t freed = (uint64_t{p.kept.size()} + static_cast<uint64_t>(p.left)) * kTileBytes;
  for (void* tile : p.kept) {
    ASAN_UNPOISON_MEMORY_REGION(tile, kTileBytes);
    p.Free(tile);
  }
  p.kept.clear();
  p.DropChunk();
  return freed;
}

}  // namespace treeray
