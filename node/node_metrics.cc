#include "node/node_metrics.h"

#include "absl/status/status.h"
#include "common/metrics_text.h"
#include "common/ray.h"

namespace treeray {

void NodeMetrics::Frame(const SlotCounters& counters, const std::vector<LinkTraffic>& traffic,
                        double seconds, const absl::Status& error) {
  absl::MutexLock lock(&mu_);
  totals_.Add(counters);
  ++frames_;
  frame_seconds_ += seconds;
  last_peak_inbox_ = counters.peak_inbox;
  for (size_t to = 0; to < traffic.size(); ++to)
    if (!traffic[to].Empty()) links_[static_cast<Slot>(to)].Add(traffic[to]);
  if (!error.ok()) ++errors_[{"frame", absl::StatusCodeToString(error.code())}];
}

void NodeMetrics::Step(const std::string& step, const grpc::Status& status, double seconds) {
  absl::MutexLock lock(&mu_);
  StepTotals& t = steps_[step];
  ++t.count;
  t.seconds += seconds;
  if (!status.ok())
    ++errors_[{step, absl::StatusCodeToString(static_cast<absl::StatusCode>(status.error_code()))}];
}

std::string NodeMetrics::Text(const Gauges& now) const {
  MetricsText m;
  const std::string slot = std::to_string(now.slot);
  m.Add("treeray_node_slot", "gauge", "The tree slot this node hosts (0 = none yet).", now.slot);
  m.Add("treeray_node_slots", "gauge", "Slots in the tree.", now.slot_count);
  m.Add("treeray_node_elements", "gauge", "Elements the slot holds.",
        static_cast<double>(now.elements), {{"slot", slot}});
  m.Add("treeray_node_capacity_elements", "gauge",
        "Elements the slot holds before balancing moves them down.",
        static_cast<double>(now.capacity), {{"slot", slot}});
  m.Add("treeray_node_store_bytes", "gauge", "Bytes of the slot's element store.",
        static_cast<double>(now.store_bytes), {{"slot", slot}});
  m.Add("treeray_node_texture_bytes", "gauge",
        "Bytes of the textures the slot holds (those its elements use).",
        static_cast<double>(now.texture_bytes), {{"slot", slot}});
  m.Add("treeray_process_resident_bytes", "gauge", "Resident set of the daemon.",
        static_cast<double>(now.memory.resident_bytes));
  m.Add("treeray_process_peak_resident_bytes", "gauge", "Peak resident set of the daemon.",
        static_cast<double>(now.memory.peak_resident_bytes));
  m.Add("treeray_process_heap_in_use_bytes", "gauge", "What malloc holds in use, all arenas.",
        static_cast<double>(now.memory.heap_in_use_bytes));
  m.Add("treeray_process_heap_free_bytes", "gauge", "What malloc keeps freed.",
        static_cast<double>(now.memory.heap_free_bytes));
  m.Add("treeray_node_packets_handled_total", "counter", "Ray and return packets handled.",
        static_cast<double>(now.rays_handled));
  absl::MutexLock lock(&mu_);
  for (int t = 0; t < kRayTypeCount; ++t)
    m.Add("treeray_node_rays_traced_total", "counter", "Rays traced here, by type.",
          static_cast<double>(totals_.trace.rays[t]),
          {{"type", RayTypeName(static_cast<RayType>(t))}});
  m.Add("treeray_node_hits_total", "counter", "Nearest-hit queries that hit.",
        static_cast<double>(totals_.trace.hits));
  m.Add("treeray_node_shadow_blocked_total", "counter", "Shadow rays blocked here.",
        static_cast<double>(totals_.trace.shadow_blocked));
  m.Add("treeray_node_visits_total", "counter", "Packets handled by search steps (node visits).",
        static_cast<double>(totals_.visits));
  m.Add("treeray_node_forwards_total", "counter", "Packets sent on to another slot.",
        static_cast<double>(totals_.forwards));
  m.Add("treeray_node_returns_total", "counter", "Return packets sent.",
        static_cast<double>(totals_.returns));
  m.Add("treeray_node_busy_seconds_total", "counter", "Seconds spent handling packets.",
        totals_.busy_seconds);
  m.Add("treeray_node_slot_cpu_seconds_total", "counter",
        "Thread CPU seconds of the slot's frame workers and ray streams.",
        totals_.slot_cpu_seconds);
  m.Add("treeray_node_frame_cpu_seconds_total", "counter",
        "The daemon's process CPU seconds in frames.", totals_.cpu_seconds);
  m.Add("treeray_node_frames_total", "counter", "Frames this node took part in.",
        static_cast<double>(frames_));
  m.Add("treeray_node_frame_seconds_total", "counter",
        "Seconds from frame start to collection, summed.", frame_seconds_);
  m.Add("treeray_node_inbox_peak_packets", "gauge",
        "Most packets in the inbox at once, last frame.", static_cast<double>(last_peak_inbox_));
  for (const auto& [to, t] : links_)
    m.Add("treeray_link_ray_packets_total", "counter", "Ray packets sent, by link.",
          static_cast<double>(t.ray_packets), {{"from", slot}, {"to", std::to_string(to)}});
  for (const auto& [to, t] : links_)
    m.Add("treeray_link_ray_bytes_total", "counter", "Bytes of ray packets sent, by link.",
          static_cast<double>(t.ray_bytes), {{"from", slot}, {"to", std::to_string(to)}});
  for (const auto& [to, t] : links_)
    m.Add("treeray_link_return_packets_total", "counter", "Return packets sent, by link.",
          static_cast<double>(t.return_packets), {{"from", slot}, {"to", std::to_string(to)}});
  for (const auto& [to, t] : links_)
    m.Add("treeray_link_return_bytes_total", "counter", "Bytes of return packets sent, by link.",
          static_cast<double>(t.return_bytes), {{"from", slot}, {"to", std::to_string(to)}});
  for (const auto& [step, t] : steps_)
    m.Add("treeray_node_steps_total", "counter", "Placements and edits run here.",
          static_cast<double>(t.count), {{"step", step}});
  for (const auto& [step, t] : steps_)
    m.Add("treeray_node_step_seconds_total", "counter", "Seconds of placements and edits, summed.",
          t.seconds, {{"step", step}});
  for (const auto& [key, n] : errors_)
    m.Add("treeray_node_errors_total", "counter", "Failed steps, by step and gRPC code.",
          static_cast<double>(n), {{"step", key.first}, {"code", key.second}});
  return m.text();
}

}  // namespace treeray
