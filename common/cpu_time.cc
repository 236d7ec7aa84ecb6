#include "common/cpu_time.h"

#include <sys/resource.h>

#include <chrono>
#include <ctime>

namespace treeray {

double ProcessCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

namespace {

// Where the calling thread's last CallbackScope ended, on both clocks.
struct CallbackMark {
  double cpu = -1;
  std::chrono::steady_clock::time_point wall;
};
thread_local CallbackMark last_callback;

}  // namespace

CpuMeter::CallbackScope::CallbackScope(CpuMeter& meter)
    : meter_(meter), start_(ThreadCpuSeconds()) {
  const CallbackMark& mark = last_callback;
  if (mark.cpu >= 0 &&
      std::chrono::steady_clock::now() - mark.wall < std::chrono::duration<double>(kCallbackGap))
    meter_.Add(start_ - mark.cpu);
}

CpuMeter::CallbackScope::~CallbackScope() {
  const double end = ThreadCpuSeconds();
  meter_.Add(end - start_);
  last_callback = {end, std::chrono::steady_clock::now()};
}

double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

}  // namespace treeray
