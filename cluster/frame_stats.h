// A frame's statistics, as the coordinator sums them from its slots' and
// a remote CLI receives them (wire::FrameSummary).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cluster/frame_counters.h"
#include "common/tree_slots.h"
#include "proto/cluster.pb.h"

namespace treeray {

struct FrameStats {
  double setup_seconds = 0;  // placement (when needed) and frame start
  double trace_seconds = 0;
  double first_pixel_seconds = 0;  // from the frame's start
  int threads = 0;
  int nodes = 1;
  Slot camera_slot = 1;
  uint64_t elements = 0;
  int spp = 1;
  int passes = 1;
  TraceCounters counters;              // all slots
  SlotCounters totals;                 // all slots
  std::vector<SlotCounters> per_slot;  // index = slot - 1
  std::vector<LinkTraffic> links;      // wire traffic, index = from * (nodes + 1) + to
  // CPU the frame took: the nodes' processes summed; when the slots share
  // one process (embedded), that process's alone.
  double cpu_seconds = 0;
  // Nodes lost during the frame and how each was replaced, in order.
  std::vector<std::string> events;
  // The most packets in flight anywhere the coordinator's polls counted:
  // the camera issues only below FrameTracer::kMaxInFlight.
  uint64_t peak_in_flight = 0;
  // The bytes of texture each slot held for the frame (index = slot - 1);
  // empty for a scene without textures.
  std::vector<uint64_t> texture_bytes;
};

// The slots' own CPU in the frame (SlotCounters::slot_cpu_seconds), summed
// and at the busiest slot; their ratio is the speedup the frame would see
// with one slot per machine and a free network: a frame takes as long as
// its busiest slot. 1 when nothing was measured.
double SlotCpuSum(const FrameStats& s);
double SlotCpuMax(const FrameStats& s);
double ModelledSpeedup(const FrameStats& s);

void ToWire(const FrameStats& s, wire::FrameSummary& out);
FrameStats FromWire(const wire::FrameSummary& in);

}  // namespace treeray
