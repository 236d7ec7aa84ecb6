// Abseil's SpinLock, built with ThreadSanitizer for the TSan builds
// (CMakeLists.txt, treeray_tsan_absl_sync), with its slow paths' "divert"
// annotations taken out. Those slow paths are exported (-rdynamic), so
// Debian's uninstrumented Abseil reaches them too: its LowLevelAlloc, say,
// when a thread's identity is made. Its inline Lock() never announced the
// lock to TSan, and a divert without that announcement trips TSan's own
// "CHECK failed: tsan_rtl.cpp:720 ((thr->ignore_sync)) > ((0))", which
// killed daemons in CI. A divert only lets TSan see synchronization inside
// SpinLockDelay's futex wait, where there is none to see; the lock and
// unlock annotations, inline in spinlock.h, are kept.
#include "absl/base/internal/tsan_mutex_interface.h"

#undef ABSL_TSAN_MUTEX_PRE_DIVERT
#undef ABSL_TSAN_MUTEX_POST_DIVERT
#define ABSL_TSAN_MUTEX_PRE_DIVERT(...)
#define ABSL_TSAN_MUTEX_POST_DIVERT(...)

#include TREERAY_ABSL_SPINLOCK_CC  // the source of Debian's package
