// Large arrays backed by transparent huge pages: an allocator for the
// arrays of element stores and covers that grow to hundreds of MB. Those
// of 4 MiB and more are mapped on their own, aligned to 2 MiB and marked
// MADV_HUGEPAGE, so that filling them faults once per 2 MiB instead of
// once per 4 KiB (the 1M-triangle mesh's load and setup spent a quarter
// of their time in page faults), and freeing them returns the memory at
// once. Smaller ones come from operator new.
#pragma once

#include <cstddef>

namespace treeray {

// `bytes` aligned to `align` (at most 4096); throws std::bad_alloc as
// operator new does.
void* AllocateLarge(size_t bytes, size_t align);
// Frees what AllocateLarge(bytes, align) returned.
void FreeLarge(void* p, size_t bytes, size_t align);
// Arrays of at least this many bytes are worth huge pages: below it, a
// touch that faults in a whole 2 MiB page costs more than it saves. At
// N = 63 the 1M mesh's slots built some 400 small cover buffers and cover
// blocks, each faulting in 2 MiB for kilobytes of data.
inline constexpr size_t kHugeArrayFrom = size_t{4} << 20;
// Maps `bytes` rounded up to RoundedToHugePages, aligned to 2 MiB and
// marked for huge pages when `huge`, for none when not (its 4 KiB pages
// then fault in as touched), or returns nullptr; munmap frees it (with
// the rounded size).
void* MapHuge(size_t bytes, bool huge = true);
inline size_t RoundedToHugePages(size_t bytes) {
  constexpr size_t kHuge = size_t{2} << 20;
  return (bytes + kHuge - 1) / kHuge * kHuge;
}

template <typename T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <typename U>
  HugePageAllocator(const HugePageAllocator<U>&) {}  // NOLINT: allocators convert implicitly
  T* allocate(size_t n) { return static_cast<T*>(AllocateLarge(n * sizeof(T), alignof(T))); }
  void deallocate(T* p, size_t n) { FreeLarge(p, n * sizeof(T), alignof(T)); }
  template <typename U>
  bool operator==(const HugePageAllocator<U>&) const {
    return true;
  }
};

}  // namespace treeray
