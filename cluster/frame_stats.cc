#include "cluster/frame_stats.h"

#include <algorithm>

#include "cluster/scene_wire.h"

namespace treeray {

double SlotCpuSum(const FrameStats& s) {
  double sum = 0;
  for (const SlotCounters& c : s.per_slot) sum += c.slot_cpu_seconds;
  return sum;
}

double SlotCpuMax(const FrameStats& s) {
  double most = 0;
  for (const SlotCounters& c : s.per_slot) most = std::max(most, c.slot_cpu_seconds);
  return most;
}

double ModelledSpeedup(const FrameStats& s) {
  const double most = SlotCpuMax(s);
  return most > 0 ? SlotCpuSum(s) / most : 1.0;
}

void ToWire(const FrameStats& s, wire::FrameSummary& out) {
  out.set_setup_seconds(s.setup_seconds);
  out.set_trace_seconds(s.trace_seconds);
  out.set_first_pixel_seconds(s.first_pixel_seconds);
  out.set_nodes(static_cast<uint32_t>(s.nodes));
  out.set_camera_slot(s.camera_slot);
  out.set_elements(s.elements);
  out.set_threads(static_cast<uint32_t>(s.threads));
  out.set_spp(static_cast<uint32_t>(s.spp));
  out.set_peak_in_flight(s.peak_in_flight);
  for (const std::string& e : s.events) out.add_events(e);
  const size_t n1 = s.per_slot.size() + 1;
  for (size_t k = 0; k < s.per_slot.size(); ++k) {
    wire::NodeFrameStats& ns = *out.add_slots();
    ns.set_slot(static_cast<uint32_t>(k + 1));
    ToWire(s.per_slot[k], *ns.mutable_counters());
    if (k < s.texture_bytes.size()) ns.set_texture_bytes(s.texture_bytes[k]);
    for (size_t to = 0; to < n1 && (k + 1) * n1 + to < s.links.size(); ++to) {
      const LinkTraffic& t = s.links[(k + 1) * n1 + to];
      if (!t.Empty()) ToWire(static_cast<Slot>(k + 1), static_cast<Slot>(to), t, *ns.add_links());
    }
  }
}

FrameStats FromWire(const wire::FrameSummary& in) {
  FrameStats s;
  s.setup_seconds = in.setup_seconds();
  s.trace_seconds = in.trace_seconds();
  s.first_pixel_seconds = in.first_pixel_seconds();
  s.nodes = static_cast<int>(in.nodes());
  s.camera_slot = in.camera_slot();
  s.elements = in.elements();
  s.threads = static_cast<int>(in.threads());
  s.spp = static_cast<int>(in.spp());
  s.peak_in_flight = in.peak_in_flight();
  s.events.assign(in.events().begin(), in.events().end());
  const size_t n = in.slots_size();
  s.per_slot.resize(n);
  s.links.resize((n + 1) * (n + 1));
  for (size_t k = 0; k < n; ++k) {
    s.per_slot[k] = FromWire(in.slots(k).counters());
    for (const wire::LinkTraffic& l : in.slots(k).links()) {
      if (l.from() > n || l.to() > n) continue;
      s.links[l.from() * (n + 1) + l.to()] = FromWire(l);
    }
  }
  for (size_t k = 0; k < n; ++k)
    if (in.slots(k).texture_bytes() > 0) s.texture_bytes.resize(n);
  for (size_t k = 0; k < s.texture_bytes.size(); ++k)
    s.texture_bytes[k] = in.slots(k).texture_bytes();
  for (const SlotCounters& c : s.per_slot) s.totals.Add(c);
  s.counters = s.totals.trace;
  s.cpu_seconds = s.totals.cpu_seconds;
  return s;
}

}  // namespace treeray
