// CPU clocks: the process's, the calling thread's, and CpuMeter, which
// adds up the thread CPU of the scopes that run a slot's work on threads
// it does not own (gRPC's callbacks), so that a slot's CPU is counted
// apart from its neighbours' in one process.
#pragma once

#include <atomic>
#include <cstdint>

namespace treeray {

double ProcessCpuSeconds();  // user + system, all threads
double ThreadCpuSeconds();   // the calling thread's (CLOCK_THREAD_CPUTIME_ID)

// Thread CPU summed over scopes on any threads; thread-safe.
class CpuMeter {
 public:
  // For a callback on a thread the transport owns (gRPC's): counts the
  // calling thread's CPU to the end of the scope, and also its CPU since
  // the previous CallbackScope on it ended, if that was less than
  // kCallbackGap ago: the transport's
  // work that brought this callback (deserializing, waking, scheduling),
  // which no slot could do without. A longer gap is the thread idling or
  // doing something else, and is left out.
  class CallbackScope {
   public:
    explicit CallbackScope(CpuMeter& meter);
    ~CallbackScope();
    CallbackScope(const CallbackScope&) = delete;
    CallbackScope& operator=(const CallbackScope&) = delete;

   private:
    CpuMeter& meter_;
    const double start_;
  };
  static constexpr double kCallbackGap = 0.005;  // wall seconds

  void Add(double seconds) {
    nanoseconds_.fetch_add(static_cast<uint64_t>(seconds * 1e9), std::memory_order_relaxed);
  }
  double seconds() const { return 1e-9 * static_cast<double>(nanoseconds_.load()); }

 private:
  std::atomic<uint64_t> nanoseconds_{0};
};

}  // namespace treeray
