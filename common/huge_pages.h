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
// Maps `bytes` rounded up to RoundedToHugePages, aligned to 2 MiB and
// marked for huge pages, or returns nullptr; munmap frees it (with the
// rounded size).
void* MapHuge(size_t bytes);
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
