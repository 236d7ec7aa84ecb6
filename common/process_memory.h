// What this process holds in memory, for `treeray status` and the
// benchmarks: the resident set (now and at its peak) from the kernel, and
// what the allocator holds, in use and free, across all its arenas (a
// resident set that grows while the heap in use does not is memory the
// allocator keeps, not a leak).
#pragma once

#include <cstdint>

namespace treeray {

struct ProcessMemory {
  uint64_t resident_bytes = 0;
  uint64_t peak_resident_bytes = 0;
  uint64_t heap_in_use_bytes = 0;  // malloc's, mapped blocks included
  uint64_t heap_free_bytes = 0;    // freed, kept by malloc
};

// Zeros where the platform does not tell (the heap figures, under ASan or
// TSan, whose allocators answer mallinfo2 with zeros). mallinfo2 walks every arena's
// free lists under its lock: not for a hot path.
ProcessMemory ReadProcessMemory();
// The same, read at most once per second (status and metrics ask often).
ProcessMemory RecentProcessMemory();

}  // namespace treeray
