#include "common/process_memory.h"

#include <malloc.h>

#include <chrono>
#include <fstream>
#include <mutex>
#include <string>

namespace treeray {

ProcessMemory ReadProcessMemory() {
  ProcessMemory m;
  std::ifstream in("/proc/self/status");
  std::string key;
  uint64_t kb = 0;
  while (in >> key) {
    if (key == "VmRSS:" && in >> kb)
      m.resident_bytes = kb * 1024;
    else if (key == "VmHWM:" && in >> kb)
      m.peak_resident_bytes = kb * 1024;
  }
#if defined(__GLIBC__) && (__GLIBC__ > 2 || __GLIBC_MINOR__ >= 33)
  const struct mallinfo2 mi = mallinfo2();
  m.heap_in_use_bytes = mi.uordblks + mi.hblkhd;
  m.heap_free_bytes = mi.fordblks;
#endif
  return m;
}

ProcessMemory RecentProcessMemory() {
  static std::mutex mu;
  static ProcessMemory last;
  static std::chrono::steady_clock::time_point at;
  std::lock_guard<std::mutex> lock(mu);
  const auto now = std::chrono::steady_clock::now();
  if (at.time_since_epoch().count() == 0 || now - at > std::chrono::seconds(1)) {
    last = ReadProcessMemory();
    at = now;
  }
  return last;
}

}  // namespace treeray
