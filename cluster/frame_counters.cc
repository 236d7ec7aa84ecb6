#include "cluster/frame_counters.h"

namespace treeray {

void TraceCounters::Add(const TraceCounters& o) {
  for (int i = 0; i < kRayTypeCount; ++i) rays[i] += o.rays[i];
  hits += o.hits;
  misses += o.misses;
  shadow_blocked += o.shadow_blocked;
}

uint64_t TraceCounters::TotalRays() const {
  uint64_t n = 0;
  for (uint64_t r : rays) n += r;
  return n;
}

void SlotCounters::Add(const SlotCounters& o) {
  trace.Add(o.trace);
  busy_seconds += o.busy_seconds;
  visits += o.visits;
  forwards += o.forwards;
  returns += o.returns;
  private_starts += o.private_starts;
  copy_tests += o.copy_tests;
  peak_waiting = std::max(peak_waiting, o.peak_waiting);
  peak_inbox = std::max(peak_inbox, o.peak_inbox);
  peak_queued_bytes = std::max(peak_queued_bytes, o.peak_queued_bytes);
  cpu_seconds += o.cpu_seconds;
  slot_cpu_seconds += o.slot_cpu_seconds;
}

}  // namespace treeray
