// One slot's part in tracing a frame: a ray packet that reaches this node
// is tested against its own elements and sent on along its route; when the
// route is done the hit node shades it and spawns the secondary rays; in
// `return` mode the hit node keeps the ray waiting until its secondary rays
// have sent back their totals. Transport-agnostic: what leaves goes to an
// Outbox (in-memory queues here, gRPC streams in the cluster).
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "cluster/frame_counters.h"
#include "cluster/packets.h"
#include "common/exact_sum.h"
#include "node/routing.h"
#include "node/slot_copies.h"
#include "node/slot_geometry.h"

namespace treeray {

class Outbox {
 public:
  virtual ~Outbox() = default;
  virtual void SendRay(Slot from, Slot to, RayPacket packet) = 0;
  virtual void SendReturn(Slot from, Slot to, ReturnPacket packet) = 0;
  virtual void AddToPixel(PixelContribution c) = 0;
  // A packet this slot cannot handle (it names an element the slot does
  // not hold, or a wait no ray here has): the frame fails with `status`
  // rather than a wrong pixel.
  virtual void Fail(absl::Status status) = 0;
};

class RayProtocol {
 public:
  // `copies`, when given, are ancestors' sets held here: a ray here tests
  // them at once and drops those stops from its route, and a hit in them
  // is shaded here.
  RayProtocol(Slot slot, std::shared_ptr<const SlotGeometry> geometry, const RoutingTable* routing,
              ShadingContext shading, RecursionMode mode,
              std::shared_ptr<const SlotCopies> copies = nullptr);

  Slot slot() const { return slot_; }
  // Starts a new ray here (a primary from the camera's node, or a secondary
  // at its hit): sends it to the first slot on its route.
  void StartRay(RayPacket packet, Outbox& out, SlotCounters& c);
  void HandleRay(RayPacket packet, Outbox& out, SlotCounters& c);
  void HandleReturn(const ReturnPacket& packet, Outbox& out, SlotCounters& c);
  size_t waiting() const;

  // StartRay for many rays at once, each going on as it would alone, so
  // counters, packets sent and pixel contributions are the one-at-a-time
  // path's. `coherent` (camera rays through neighbouring pixels): what
  // they test here (their own set and the copies) is tested in Embree
  // packets of rays of one kind. Rays that arrive from peers have
  // scattered, and packets cost them more than they save (HandleRay).
  // (`rays` is used up.)
  void StartRays(std::vector<RayPacket>& rays, bool coherent, Outbox& out, SlotCounters& c);

  // Whether this slot traces runs: at one slot, or at a slot that holds
  // copies of the whole scene, every ray starts and ends here, so camera
  // rays can be traced breadth first, a wave at a time, in Embree packets
  // (in return mode each ray waits for its children's totals in a record
  // of the run, not on the stack).
  bool TracesRuns() const;
  // Traces `rays` and everything they spawn that way (`rays` is used up).
  // The pixel contributions are the ray-at-a-time path's, and pixel sums
  // and return totals are exact, so the image is the same; so are the
  // counters, but that the whole scene's copies count rays as copy tests,
  // not as visits.
  void TraceRun(std::vector<RayWork>& rays, Outbox& out, SlotCounters& c);

 private:
  // `blocked`: a shadow ray that met an occluder.
  void Finish(const RayPacket& p, const Vec3& radiance_or_factor, Outbox& out, SlotCounters& c,
              bool blocked = false);
  // A finished ray's total to where it is awaited (here, a peer, or the pixel).
  void SendBack(ReturnPacket rp, Outbox& out, SlotCounters& c);
  void Shade(RayPacket packet, Outbox& out, SlotCounters& c);
  // Sends a packet to a peer; first parks every ray this thread is shading
  // (return mode), since the answers can now come back on another thread.
  void Forward(Slot to, RayPacket packet, Outbox& out, SlotCounters& c);
  struct OpenFrame;
  void Park(OpenFrame& f, SlotCounters& c);
  // The return-mode rays this thread is shading, outermost first.
  static thread_local std::vector<OpenFrame*> open_frames_;
  // A new ray's count and its route, planned from here.
  void Begin(RayPacket& packet, SlotCounters& c) const;
  // What a searching ray needs next at this slot.
  enum class Step : uint8_t {
    kCopies,  // a test against the copies held here
    kHere,    // a test against this slot's own set
    kGone,    // nothing: it left for a peer, or its search ended here
  };
  // Advances a searching ray to its next test here: when the route still
  // names a slot the copies cover, kCopies; else on to the next stop that
  // its interval still meets (kHere when that is this slot; a peer gets the
  // packet); when none is left the search is over and the hit is shaded or
  // the ray finished.
  Step Advance(RayPacket& packet, Outbox& out, SlotCounters& c);
  // Advances and tests until the ray leaves or ends (one ray at a time).
  void SendOn(RayPacket packet, Outbox& out, SlotCounters& c);
  // Drops the route's stops that the copies cover (the ray is tested
  // against them now).
  void DropCopiedStops(RayPacket& packet, SlotCounters& c) const;
  // A test's answer: a nearer hit is recorded as shaded at this slot.
  void Record(RayPacket& packet, const Hit& h) const;
  // Tests the rays at `at` in `rays` against `x` (in packets of one kind
  // when `coherent`); a blocked shadow ray is finished and its index
  // dropped from `at`.
  void TestInPackets(const SlotIntersector& x, std::vector<RayPacket>& rays,
                     std::vector<uint32_t>& at, bool coherent, Outbox& out, SlotCounters& c);
  // Runs rays whose steps are given in `steps` until each has left or ended.
  void RunWave(std::vector<RayPacket>& rays, std::vector<Step>& steps, bool coherent, Outbox& out,
               SlotCounters& c);
  // The element of p's best hit, which this slot holds or holds a copy of.
  absl::StatusOr<Element> ElementAt(const RayPacket& p) const;

  struct Waiting {
    ExactSum total;  // order-independent: children return in any order
    Vec3 factor{1};
    uint32_t remaining = 0;
    uint32_t pixel = 0;
    ReturnAddress ret;
  };

  const Slot slot_;
  std::shared_ptr<const SlotGeometry> geometry_;
  std::shared_ptr<const SlotCopies> copies_;
  const RoutingTable* routing_;
  ShadingContext shading_;
  const RecursionMode mode_;
  // Parked rays (return mode), sharded so that workers seldom share a
  // lock: wait id modulo kShards names the shard. Ids come from one counter.
  static constexpr int kShards = 64;
  struct Shard {
    mutable absl::Mutex mu;
    absl::flat_hash_map<uint64_t, Waiting> waiting ABSL_GUARDED_BY(mu);
  };
  std::unique_ptr<Shard[]> shards_{new Shard[kShards]};
  std::atomic<uint64_t> next_id_{1};
  std::atomic<uint64_t> waiting_count_{0};
};

}  // namespace treeray
