// Happens-before that gRPC and Embree give and ThreadSanitizer cannot see:
// both are Debian's, built without TSan, so work handed to one of their
// threads (a reactor's completion, an Embree build callback on a TBB
// worker) looks unordered with the thread that handed it over. The handing
// side releases on an address before the handoff, the callback acquires it
// first and releases it last, and the handing side acquires it again after
// the handoff returns; outside TSan builds all of these are nothing.
#pragma once

#if defined(__SANITIZE_THREAD__)
extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
extern "C" void __tsan_ignore_thread_begin();
extern "C" void __tsan_ignore_thread_end();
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

// Around one of gRPC's Start* calls on a stream (and the stream's
// creation): the memory accesses this thread makes inside it go
// unrecorded. gRPC's header code sets up its callback tag there, memory
// that gRPC's own threads then run and free with a handoff TSan cannot
// see; only this thread's accesses for the length of the call are
// dropped, its synchronization still counts.
class GrpcStartScope {
 public:
  GrpcStartScope() {
#if defined(__SANITIZE_THREAD__)
    __tsan_ignore_thread_begin();
#endif
  }
  ~GrpcStartScope() {
#if defined(__SANITIZE_THREAD__)
    __tsan_ignore_thread_end();
#endif
  }
  GrpcStartScope(const GrpcStartScope&) = delete;
  GrpcStartScope& operator=(const GrpcStartScope&) = delete;
};

}  // namespace treeray
