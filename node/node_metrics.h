// What a node daemon counts since it started, for its /metrics endpoint
// (Prometheus text format, `treeray-node --metrics H:P`): rays traced by
// type, packets and bytes sent per link, frames with their seconds and
// inbox peaks, placements and edits with their seconds, and errors by step
// and gRPC code; the slot's elements, store bytes and the process's memory
// are read at scrape time. Thread-safe.
#pragma once

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "common/process_memory.h"
#include "node/peer_links.h"
#include "node/ray_protocol.h"

namespace treeray {

class NodeMetrics {
 public:
  // A frame this node took part in, as collected: its counters and its
  // traffic by destination slot (index = slot).
  void Frame(const SlotCounters& counters, const std::vector<LinkTraffic>& traffic, double seconds,
             const absl::Status& error);
  // A placement or an edit (`step`) that ended with `status`.
  void Step(const std::string& step, const grpc::Status& status, double seconds);

  // What holds at scrape time.
  struct Gauges {
    uint32_t slot = 0;  // 0 = not configured
    uint32_t slot_count = 0;
    uint64_t elements = 0;
    uint64_t capacity = 0;
    uint64_t store_bytes = 0;
    uint64_t texture_bytes = 0;  // of the textures the slot holds
    uint64_t rays_handled = 0;
    ProcessMemory memory;
  };
  std::string Text(const Gauges& now) const;

 private:
  struct StepTotals {
    uint64_t count = 0;
    double seconds = 0;
  };
  mutable absl::Mutex mu_;
  SlotCounters totals_ ABSL_GUARDED_BY(mu_);
  uint64_t frames_ ABSL_GUARDED_BY(mu_) = 0;
  double frame_seconds_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t last_peak_inbox_ ABSL_GUARDED_BY(mu_) = 0;
  std::map<Slot, LinkTraffic> links_ ABSL_GUARDED_BY(mu_);  // by destination slot
  std::map<std::string, StepTotals> steps_ ABSL_GUARDED_BY(mu_);
  std::map<std::pair<std::string, std::string>, uint64_t> errors_
      ABSL_GUARDED_BY(mu_);  // (step, code)
};

}  // namespace treeray
