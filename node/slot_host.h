// One slot of the tree as a node hosts it: its configuration, its share of
// the scene (interval state and geometry), its tracing workers and the
// frame they trace (node/frame_tracer.h). Placement (slot_placer.h) and
// edits (slot_editor.h) take and give back the slot's state through the
// claims below; the gRPC service (node_service.h) checks callers and
// calls into these. Thread-safe.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "cluster/channels.h"
#include "common/embree_device.h"
#include "common/interval_tree.h"
#include "common/placement_plan.h"
#include "common/process_memory.h"
#include "node/frame_tracer.h"
#include "node/node_metrics.h"
#include "node/slot_copies.h"
#include "node/slot_geometry.h"
#include "node/slot_textures.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class SlotEdit;

struct NodeOptions {
  int threads = 0;  // tracing workers; 0 = all cores
  ChannelFactory channels = TcpChannels();
  bool log = false;                      // a line on stderr for each configuration and frame
  std::shared_ptr<EmbreeDevice> device;  // shared by nodes in one process; null = own
  // What the node may hold (treeray-node --memory): a slot whose share
  // needs more fails placement, naming itself and the shortfall. 0 = the
  // machine's physical memory.
  uint64_t memory_bytes = 0;
  // The cluster's token (--token-file): every call must carry it, unless
  // the caller showed a certificate from the cluster's CA. Empty = none.
  std::string token;
};

// The machine's physical memory in bytes.
uint64_t PhysicalMemoryBytes();

class SlotHost {
 public:
  // What the coordinator configured the slot with (wire::NodeConfig, checked).
  struct Config {
    Slot slot = 0;
    Slot slot_count = 0;
    uint64_t capacity = 0;
    std::vector<std::string> peers;  // index = slot - 1
    std::vector<Material> materials;
    std::vector<Light> lights;
    uint32_t element_count = 0;
    uint64_t scene_version = 0;
    double ray_reach = 0;
    uint64_t edit_key = 0;
    SlotSplit split;  // keeps all at a slot with no children
    uint32_t texture_count = 0;
  };

  explicit SlotHost(NodeOptions options);
  ~SlotHost();
  SlotHost(const SlotHost&) = delete;
  SlotHost& operator=(const SlotHost&) = delete;

  // Ends any frame and joins the workers.
  void Stop();
  const NodeOptions& options() const { return options_; }
  // The configured slot, for messages (0 before a configuration).
  Slot slot() const { return config_slot_.load(); }
  // What the slot may hold: --memory, else the machine's memory.
  uint64_t memory_bytes() const;
  // What the daemon holds now over its start-up footprint (what --memory
  // is counted over).
  uint64_t UsedBytes() const;

  // A new configuration: any frame ends, the share is dropped, and one
  // placement may follow. INVALID_ARGUMENT names what is wrong.
  absl::Status Configure(const wire::NodeConfig& config);

  // Frames.
  absl::Status StartFrame(const wire::FrameSetup& setup);
  // Frame `id` when it is the one running; FAILED_PRECONDITION otherwise.
  absl::StatusOr<std::shared_ptr<FrameTracer>> Frame(uint64_t id);
  // The frame running, if any.
  std::shared_ptr<FrameTracer> RunningFrame();
  // Closes a frame: its workers leave it and fold their counts.
  static void CloseFrame(const std::shared_ptr<FrameTracer>& f) { f->Close(); }
  // Ends frame `id` if it is the one running.
  void AbortFrame(uint64_t id);

  // Textures (node/slot_textures.h): what the slot's elements use and it
  // lacks, for scene version `version` (FAILED_PRECONDITION for another).
  absl::StatusOr<std::vector<uint32_t>> NeedTextures(uint64_t version);
  SlotTextures& textures() { return textures_; }

  // What the slot holds and has done, for status, /metrics and Inspect.
  void FillStatus(const ProcessMemory& memory, wire::NodeStatus& status);
  NodeMetrics::Gauges Gauges();
  void FillInspection(wire::NodeStatus& status);

  // A peer's stub, made on first use; null for no such slot.
  wire::NodeService::Stub* Peer(Slot k);
  // The Embree device placement and edits build with: the one given,
  // else one made once.
  absl::StatusOr<std::shared_ptr<EmbreeDevice>> Device();

  // Placement: the configuration, claimed for one placement (a second one
  // fails); given back when the placement fails; committed with the
  // share it placed (ABORTED when reconfigured meanwhile).
  absl::StatusOr<std::shared_ptr<const Config>> ClaimPlacement();
  void ReleasePlacement(const std::shared_ptr<const Config>& cfg);
  absl::Status CommitPlacement(const std::shared_ptr<const Config>& cfg,
                               std::unique_ptr<SlotState> state,
                               std::shared_ptr<const SlotGeometry> geometry,
                               const std::string& where);

  // An edit's hold on the slot: its configuration, geometry and interval
  // state, taken out and put back once done. Edits run one at a time
  // (edit_mu()); a slot asks only its children, so the tree's edits cannot
  // wait on each other in a cycle.
  struct EditHold {
    std::shared_ptr<const Config> config;
    std::shared_ptr<const Config> new_config;  // set when the edit changes it
    std::shared_ptr<const SlotGeometry> geometry;
    std::unique_ptr<SlotState> state;
    std::string where;  // "slot 3: edit: "
  };
  absl::Mutex& edit_mu() ABSL_LOCK_RETURNED(edit_mu_) { return edit_mu_; }
  // Fails unless `key` is the configuration's edit key.
  absl::StatusOr<EditHold> HoldForEdit(const char* step, uint64_t key)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(edit_mu_);
  // Puts the state back with the slot's new geometry (when its elements
  // changed) and its new configuration; ABORTED when reconfigured meanwhile.
  absl::Status ReleaseEdit(EditHold& hold, std::shared_ptr<const SlotGeometry> geometry,
                           bool changed) ABSL_EXCLUSIVE_LOCKS_REQUIRED(edit_mu_);

  // The configuration and the geometry it placed, for the copies sent down
  // (node/slot_copier.h); FAILED_PRECONDITION when no scene is held.
  struct Share {
    std::shared_ptr<const Config> config;
    std::shared_ptr<const SlotGeometry> geometry;
  };
  absl::StatusOr<Share> HeldShare();
  // The copies this slot holds from now on (ABORTED when
  // reconfigured since `cfg`); null drops them.
  absl::Status SetCopies(const std::shared_ptr<const Config>& cfg,
                         std::shared_ptr<const SlotCopies> copies, const std::string& where);

 private:
  // Joins every frame started, in turn, until Stop().
  void WorkerLoop(int worker);
  // The textures the slot's share and copies use (cached while they stay
  // the same); empty for a scene without textures.
  std::vector<uint32_t> UsedTextures();

  const NodeOptions options_;
  const int threads_;
  std::atomic<uint32_t> config_slot_{0};  // for messages, read without the lock
  // The resident set at the first configuration, before any scene.
  std::atomic<uint64_t> start_resident_bytes_{0};
  std::shared_ptr<EmbreeDevice> device_ ABSL_GUARDED_BY(mu_);

  // One edit (or extreme query) at a time.
  absl::Mutex edit_mu_ ABSL_ACQUIRED_BEFORE(mu_);
  absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<const Config> config_ ABSL_GUARDED_BY(mu_);
  std::unique_ptr<SlotState> state_ ABSL_GUARDED_BY(mu_);
  // One placement per configuration: a second Place (a stray or hostile
  // call) would replace the slot's share behind the coordinator's back. A
  // placement that fails places nothing and gives the claim back.
  bool placement_taken_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<const SlotGeometry> geometry_ ABSL_GUARDED_BY(mu_);
  std::shared_ptr<const SlotCopies> copies_ ABSL_GUARDED_BY(mu_);  // null: none
  std::vector<std::unique_ptr<wire::NodeService::Stub>> peers_
      ABSL_GUARDED_BY(mu_);                                   // index = slot
  std::shared_ptr<FrameTracer> frame_ ABSL_GUARDED_BY(mu_);   // the frame running, if any
  std::shared_ptr<FrameTracer> latest_ ABSL_GUARDED_BY(mu_);  // the last one started
  uint64_t frame_generation_ ABSL_GUARDED_BY(mu_) = 0;
  std::atomic<uint64_t> rays_handled_{0};  // since start, for status
  uint64_t edits_applied_ ABSL_GUARDED_BY(mu_) = 0;
  // Configurations an edit replaced (new lights): geometries built before
  // still point at their materials and lights.
  std::vector<std::shared_ptr<const Config>> retired_configs_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread> workers_;
  SlotTextures textures_;
  struct UsedTexturesCache {
    const void* config = nullptr;
    const void* geometry = nullptr;
    const void* copies = nullptr;
    std::vector<uint32_t> used;
  };
  UsedTexturesCache used_textures_ ABSL_GUARDED_BY(mu_);
};

}  // namespace treeray
