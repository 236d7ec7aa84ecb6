// Happens-before that gRPC gives and ThreadSanitizer cannot see: gRPC is
// Debian's, built without TSan, so a reactor's operation started on one
// thread and its completion run on another look unordered. A reactor
// releases before each Start* and acquires at the top of each On*
// callback, on its own address; outside TSan builds both are nothing.
#pragma once

#if defined(__SANITIZE_THREAD__)
extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
#endif

namespace treeray {

inline void HandoffRelease([[maybe_unused]] const void* reactor) {
#if defined(__SANITIZE_THREAD__)
  __tsan_release(const_cast<void*>(reactor));
#endif
}

inline void HandoffAcquire([[maybe_unused]] const void* reactor) {
#if defined(__SANITIZE_THREAD__)
  __tsan_acquire(const_cast<void*>(reactor));
#endif
}

}  // namespace treeray
