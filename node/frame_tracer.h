// One frame at one node: its inbox of packets from peers, the loop each
// worker runs (take packets, trace them with RayProtocol, send what leaves in
// batches on the node's PeerLinks, and at the camera's node issue the
// primary rays while the cluster has room), and the frame's film and
// counters. It knows the ray streams only as PeerLinks and ExchangeReceiver;
// the node's gRPC service (node/node_service.h) validates what the
// coordinator asks and converts statuses at its edge.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/synchronization/mutex.h"
#include "cluster/film.h"
#include "cluster/scene_wire.h"
#include "common/camera.h"
#include "node/peer_links.h"
#include "node/ray_protocol.h"
#include "node/routing.h"
#include "node/slot_copies.h"
#include "node/slot_geometry.h"

namespace treeray {

class Inbox;

// Runs of primaries dealt by shares (index = slot - 1): the runs among
// [0, runs) that `slot` issues, in order. Every run goes to exactly one
// slot, each slot's spread over [0, runs), in proportion to its share.
std::vector<uint64_t> DealtRuns(const std::vector<double>& shares, Slot slot, uint64_t runs);

class FrameTracer {
 public:
  struct Setup {
    uint64_t id = 0;
    Slot slot = 0;
    Slot slot_count = 0;
    Slot camera_slot = 0;
    FrameSettings settings;
    std::vector<Box> c_boxes;  // index = slot: the routing table
    std::shared_ptr<const SlotGeometry> geometry;
    std::shared_ptr<const SlotCopies> copies;  // ancestors' sets held here; may be null
    // The scene's shading data, kept alive by `owner` for the frame's life.
    const std::vector<Material>* materials = nullptr;
    const std::vector<Light>* lights = nullptr;
    std::shared_ptr<const void> owner;
    std::shared_ptr<const TextureSet> textures;  // null: the scene has none
    uint32_t element_count = 0;
    std::function<wire::NodeService::Stub*(Slot)> peers;
    int workers = 1;  // how many will call Work
    // Every slot issues primaries, runs of pixels dealt in turn, from the
    // first poll on (when every slot has started); else the camera's
    // slot issues them all, from the start.
    bool spread_primaries = false;
    // Spread: each slot's share of the runs (index = slot - 1); empty =
    // even (rounds of N runs, one to each slot).
    std::vector<double> issue_shares;
  };
  explicit FrameTracer(Setup setup);
  ~FrameTracer();
  FrameTracer(const FrameTracer&) = delete;
  FrameTracer& operator=(const FrameTracer&) = delete;

  uint64_t id() const { return setup_.id; }
  Slot slot() const { return setup_.slot; }
  // Primaries are issued only while fewer packets than this are in flight
  // in the whole cluster (as last counted, with what the camera issued
  // since), so queues stay bounded whatever the image size: every other
  // packet descends from a primary.
  static constexpr int64_t kMaxInFlight = 1 << 16;

  // One worker's part of the frame, until Close(); each of the `workers`
  // calls it once. `handled` counts the node's packets across frames.
  void Work(int worker, std::atomic<uint64_t>& handled);
  // Ends the frame: the workers leave (this waits for them) and the streams
  // to peers end. Idempotent.
  void Close();

  // What the coordinator's poll learns; `cluster_in_flight` is its last
  // count of packets in flight anywhere, which lets the camera issue.
  struct State {
    uint64_t sent = 0, handled = 0;
    bool issuing_done = false;
    uint64_t pixels_issued = 0;
    uint64_t rays_traced = 0;
    absl::Status error;
  };
  State Poll(int64_t cluster_in_flight);
  absl::Status error();

  // After Close(): the pixel sums, the counters (with the inbox and stream
  // peaks and the process's CPU in the frame) and the traffic by
  // destination slot.
  const Film& film() const { return *film_; }
  SlotCounters counters();
  std::vector<LinkTraffic> traffic();
  double first_pixel_seconds() const { return first_pixel_seconds_.load(); }
  // Since the frame started here.
  double seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

  // The reactor for one peer's incoming stream; it holds `self` (this
  // frame's owner) until the stream ends.
  grpc::ServerReadReactor<wire::RayBatch>* NewReader(wire::ExchangeSummary* summary,
                                                     std::shared_ptr<const void> self);

 private:
  using Clock = std::chrono::steady_clock;
  bool IsCamera() const { return setup_.camera_slot == setup_.slot; }
  // Whether this slot issues primaries in this frame.
  bool Issues() const { return setup_.spread_primaries || IsCamera(); }
  // The first pixel of this slot's run `run` (pixel_end_ or beyond: none).
  uint64_t RunStart(uint64_t run) const;
  bool IssuingDone() const;
  void Fail(const absl::Status& st);
  // Issues the next run of primary rays; false when there was no room.
  bool IssuePrimaries(Outbox& out, SlotCounters& c);

  const double setup_cpu_start_;  // this thread's CPU as the frame began
  const Setup setup_;
  const uint64_t pixels_total_;
  const uint64_t pixel_end_;   // the camera issues [first_pixel, pixel_end_)
  const uint64_t run_pixels_;  // pixels per run of primaries
  // Spread by shares: the runs this slot issues, in order.
  std::vector<uint64_t> own_runs_;
  const Clock::time_point start_ = Clock::now();
  const double cpu_start_;
  RoutingTable routing_;
  Camera camera_;
  std::unique_ptr<RayProtocol> node_;
  std::unique_ptr<Film> film_;
  std::unique_ptr<Inbox> inbox_;
  std::unique_ptr<ExchangeReceiver> receiver_;
  PeerLinks links_;  // shared by the workers

  // Termination (the coordinator's double count) and admission.
  std::atomic<uint64_t> sent_{0}, handled_{0};
  std::atomic<uint64_t> next_run_{0};       // this slot's runs, in turn
  std::atomic<uint64_t> pixels_issued_{0};  // by this slot
  std::atomic<bool> may_issue_{false};      // spread: after the first poll
  std::atomic<int> issuing_{0};
  std::atomic<int64_t> cluster_in_flight_{0};
  // Packets this slot sent while issuing: all, and as of the last two polls.
  std::atomic<int64_t> issued_{0}, issued_mark_{0}, issued_counted_{0};
  std::atomic<bool> closing_{false};
  std::atomic<bool> first_pixel_seen_{false};
  std::atomic<double> first_pixel_seconds_{-1};
  std::vector<std::atomic<uint64_t>> rays_by_worker_;

  absl::Mutex mu_;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
  int workers_left_ ABSL_GUARDED_BY(mu_) = 0;
  bool closed_ ABSL_GUARDED_BY(mu_) = false;
  SlotCounters counters_ ABSL_GUARDED_BY(mu_);
  std::vector<LinkTraffic> traffic_ ABSL_GUARDED_BY(mu_);
};

}  // namespace treeray
