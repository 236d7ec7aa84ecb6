// What a frame counts: rays by type at a slot (TraceCounters), a slot's
// handling of packets (SlotCounters) and the traffic on one link between
// two slots (LinkTraffic). Nodes fill them, the coordinator sums them into
// a frame's statistics (cluster/frame_stats.h).
#pragma once

#include <array>
#include <cstdint>

#include "common/ray.h"

namespace treeray {

// Counters a slot keeps while tracing; summed across workers.
struct TraceCounters {
  std::array<uint64_t, kRayTypeCount> rays{};  // traced, by type
  uint64_t hits = 0;
  uint64_t misses = 0;
  uint64_t shadow_blocked = 0;

  void Add(const TraceCounters& o);
  uint64_t TotalRays() const;
};

struct SlotCounters {
  TraceCounters trace;          // rays traced here by type, hits, misses
  double busy_seconds = 0;      // time spent handling packets here
  uint64_t visits = 0;          // search steps run here (a node visit)
  uint64_t forwards = 0;        // packets sent to another slot
  uint64_t returns = 0;         // return packets sent
  uint64_t private_starts = 0;  // routes searched from a private area, not the root
  uint64_t copy_tests = 0;      // rays tested against copies held here
  uint64_t peak_waiting = 0;    // most rays waiting at once (return mode)
  // Set by the node host: most packets in its inbox at once, most bytes
  // queued on its outgoing streams, and its process's CPU time in the
  // frame (in one process every slot measures the same process).
  uint64_t peak_inbox = 0;
  uint64_t peak_queued_bytes = 0;
  double cpu_seconds = 0;
  // Thread CPU of this slot's own work: its workers and its streams'
  // callbacks. Unlike cpu_seconds it is the slot's alone when slots share
  // a process, and it leaves out what no slot does itself (gRPC's
  // transport threads, the coordinator's polls): what one slot per
  // machine would need.
  double slot_cpu_seconds = 0;
  void Add(const SlotCounters& o);
};

struct LinkTraffic {
  uint64_t ray_packets = 0, ray_bytes = 0;
  uint64_t return_packets = 0, return_bytes = 0;
  void Add(const LinkTraffic& o) {
    ray_packets += o.ray_packets;
    ray_bytes += o.ray_bytes;
    return_packets += o.return_packets;
    return_bytes += o.return_bytes;
  }
  bool Empty() const { return ray_packets + return_packets == 0; }
};

}  // namespace treeray
