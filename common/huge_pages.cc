#include "common/huge_pages.h"

#include <sys/mman.h>

#include <cstdint>
#include <new>

namespace treeray {
namespace {

constexpr size_t kHuge = size_t{2} << 20;
constexpr size_t kLargeFrom = kHugeArrayFrom;

size_t Rounded(size_t bytes) { return RoundedToHugePages(bytes); }

}  // namespace

void* MapHuge(size_t bytes, bool huge) {
  // Mapped a huge page larger, then trimmed to a 2 MiB boundary: only an
  // aligned range can be backed by huge pages.
  const size_t size = Rounded(bytes);
  void* raw =
      mmap(nullptr, size + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) return nullptr;
  const uintptr_t start = reinterpret_cast<uintptr_t>(raw);
  const uintptr_t aligned = (start + kHuge - 1) / kHuge * kHuge;
  if (aligned > start) munmap(raw, aligned - start);
  const uintptr_t end = aligned + size, raw_end = start + size + kHuge;
  if (raw_end > end) munmap(reinterpret_cast<void*>(end), raw_end - end);
  void* p = reinterpret_cast<void*>(aligned);
  // A hint either way: where the kernel gives huge pages to every aligned
  // mapping (THP "always"), a small array must say it wants none.
  (void)madvise(p, size, huge ? MADV_HUGEPAGE : MADV_NOHUGEPAGE);
  return p;
}

void* AllocateLarge(size_t bytes, size_t align) {
  if (bytes < kLargeFrom) return ::operator new(bytes, std::align_val_t(align));
  void* p = MapHuge(bytes);
  if (p == nullptr) throw std::bad_alloc();
  return p;
}

void FreeLarge(void* p, size_t bytes, size_t align) {
  if (p == nullptr) return;
  if (bytes < kLargeFrom) {
    ::operator delete(p, std::align_val_t(align));
    return;
  }
  munmap(p, Rounded(bytes));
}

}  // namespace treeray
