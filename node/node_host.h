// One node of the tree of processors as a gRPC service: the slot it
// hosts, its share of the scene (placed by the per-slot balancing step and
// held in its own Embree intersector), its workers, and the frame they
// trace (node/frame_tracer.h). It checks what the coordinator asks and
// converts statuses at this edge. The treeray-node daemon serves it over
// TCP, the embedded renderer over in-process channels; the code is one.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/synchronization/mutex.h"
#include "common/embree_device.h"
#include "common/interval_tree.h"
#include "node/frame_tracer.h"
#include "node/node_metrics.h"
#include "node/processor.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class SlotEdit;

// How a process reaches an address: TCP for daemons, an in-process
// server's channel for the embedded renderer.
using ChannelFactory = std::function<std::shared_ptr<grpc::Channel>(const std::string& address)>;
ChannelFactory TcpChannels();
// Film tiles, image tiles and element batches can exceed gRPC's 4 MiB
// default; every channel and server of the cluster allows this much.
inline constexpr int kMaxMessageBytes = 64 << 20;
grpc::ChannelArguments ClusterChannelArgs();

struct NodeOptions {
  int threads = 0;  // tracing workers; 0 = all cores
  ChannelFactory channels = TcpChannels();
  bool log = false;  // a line on stderr for each configuration and frame
  std::shared_ptr<EmbreeDevice> device;  // shared by nodes in one process; null = own
  // What the node may hold (treeray-node --memory): a slot whose share
  // needs more fails placement, naming itself and the shortfall. 0 = the
  // machine's physical memory.
  uint64_t memory_bytes = 0;
};

// The machine's physical memory in bytes.
uint64_t PhysicalMemoryBytes();

// Exchange (the ray streams) runs on gRPC's callback API, the control
// calls on the sync one.
class NodeHost final : public wire::NodeService::WithCallbackMethod_Exchange<wire::NodeService::Service> {
 public:
  explicit NodeHost(NodeOptions options);
  ~NodeHost() override;
  NodeHost(const NodeHost&) = delete;
  NodeHost& operator=(const NodeHost&) = delete;

  // Ends any frame and joins the workers; RPCs after it fail.
  void Stop();

  grpc::Status Configure(grpc::ServerContext*, const wire::NodeConfig* config, wire::Empty*) override;
  // Place for a tree of one slot in this process (the embedded default at
  // N = 1): the slot keeps `elements` as they are, shared, not streamed.
  absl::StatusOr<wire::PlaceReply> PlaceWhole(std::shared_ptr<const ElementStore> elements);
  grpc::Status Place(grpc::ServerContext*, grpc::ServerReader<wire::ElementBatch>* reader,
                     wire::PlaceReply* reply) override;
  // What it counted since it started, as Prometheus text (/metrics).
  std::string MetricsText();
  grpc::Status StartFrame(grpc::ServerContext*, const wire::FrameSetup* setup, wire::Empty*) override;
  grpc::Status Poll(grpc::ServerContext*, const wire::FrameQuery* query, wire::FrameState* state) override;
  grpc::Status CollectFrame(grpc::ServerContext*, const wire::FrameQuery* query,
                            grpc::ServerWriter<wire::FrameOutput>* writer) override;
  grpc::Status AbortFrame(grpc::ServerContext*, const wire::FrameQuery* query, wire::Empty*) override;
  grpc::Status GetStatus(grpc::ServerContext*, const wire::Empty*, wire::NodeStatus* status) override;
  grpc::Status Inspect(grpc::ServerContext*, const wire::Empty*, wire::NodeStatus* status) override;
  grpc::Status Edit(grpc::ServerContext*, const wire::EditBatch* batch, wire::EditReply* reply) override;
  grpc::Status Extreme(grpc::ServerContext*, const wire::ExtremeRequest* request, wire::ExtremeReply* reply) override;
  grpc::ServerReadReactor<wire::RayBatch>* Exchange(grpc::CallbackServerContext*,
                                                    wire::ExchangeSummary* summary) override;

 private:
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
  };

  // Joins every frame started, in turn, until Stop().
  void WorkerLoop(int worker);
  // Closes a frame: its workers leave it and fold their counts.
  void CloseFrame(const std::shared_ptr<FrameTracer>& f);
  wire::NodeService::Stub* Peer(Slot k);
  // The Embree device placement builds with: the one given, else one made once.
  absl::Status EnsureDevice();
  std::shared_ptr<FrameTracer> CurrentFrame(uint64_t id, grpc::Status* error);
  // The configuration, claimed for one placement; null with `error` set
  // when not configured or already placed since.
  std::shared_ptr<const Config> ClaimPlacement(grpc::Status* error);
  // Gives a failed placement's claim back (when still configured so).
  void ReleasePlacement(const std::shared_ptr<const Config>& cfg);

  // An edit's hold on the slot (under edit_mu_): its configuration,
  // intersector and interval state, taken out and put back once done.
  struct EditHold;
  // Fails unless `key` is the configuration's edit key.
  absl::StatusOr<EditHold> HoldForEdit(const char* step, uint64_t key);
  // Puts the state back, with the slot's new intersector when its
  // elements changed (built here) and its new configuration.
  // What an edit built: slots whose intersector changed, and the
  // elements those builds put into a BVH (only what changed, mostly).
  struct Rebuilds {
    uint32_t slots = 0;
    uint64_t elements = 0;
    template <typename Reply>
    void AddFrom(const Reply& r) {
      slots += r.rebuilt();
      elements += r.built();
    }
    template <typename Reply>
    void AddTo(Reply& r) const {
      r.set_rebuilt(r.rebuilt() + slots);
      r.set_built(r.built() + elements);
    }
  };
  absl::Status Release(EditHold& hold, SlotEdit& edit, Rebuilds* rebuilt,
                       absl::StatusOr<std::shared_ptr<const Processor>> prebuilt = nullptr, uint64_t prebuilt_at = 0);
  // The slot's processor after `edit` (Processor::Edited over its store now).
  absl::StatusOr<std::shared_ptr<const Processor>> BuildFor(const EditHold& hold, const SlotEdit& edit);
  // After an element left the C area of `state`: pulls the extreme
  // element of a child's subtree up while a rule fails (IntervalTree::Repair
  // across nodes). Summaries of the slots changed below go to `slots`.
  absl::Status RepairRules(const Config& cfg, SlotState& state, SlotEdit& edit,
                           google::protobuf::RepeatedPtrField<wire::SlotSummary>* slots, uint64_t* transfers,
                           Rebuilds* rebuilt);
  static void Summarize(const SlotState& state, wire::SlotSummary& out);

  // Place and Edit, timed and counted by the overrides.
  grpc::Status PlaceSlot(grpc::ServerContext*, grpc::ServerReader<wire::ElementBatch>* reader, wire::PlaceReply* reply);
  grpc::Status EditSlot(const wire::EditBatch* batch, wire::EditReply* reply);

  const NodeOptions options_;
  const int threads_;
  NodeMetrics metrics_;
  std::shared_ptr<EmbreeDevice> device_;

  absl::Mutex mu_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<const Config> config_ ABSL_GUARDED_BY(mu_);
  std::unique_ptr<SlotState> state_ ABSL_GUARDED_BY(mu_);
  // One placement per configuration: a second Place (a stray or hostile
  // call) would replace the slot's share behind the coordinator's back. A
  // placement that fails places nothing and gives the claim back.
  bool placement_taken_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<const Processor> processor_ ABSL_GUARDED_BY(mu_);
  std::vector<std::unique_ptr<wire::NodeService::Stub>> peers_ ABSL_GUARDED_BY(mu_);  // index = slot
  std::shared_ptr<FrameTracer> frame_ ABSL_GUARDED_BY(mu_);   // the frame running, if any
  std::shared_ptr<FrameTracer> latest_ ABSL_GUARDED_BY(mu_);  // the last one started
  uint64_t frame_generation_ ABSL_GUARDED_BY(mu_) = 0;
  std::atomic<uint64_t> rays_handled_{0};  // since start, for status
  // One edit (or extreme query) at a time; a slot asks only its children,
  // so the tree's edits cannot wait on each other in a cycle.
  absl::Mutex edit_mu_ ABSL_ACQUIRED_BEFORE(mu_);
  uint64_t edits_applied_ ABSL_GUARDED_BY(mu_) = 0;
  // Configurations an edit replaced (new lights): intersectors built
  // before still point at their materials and lights.
  std::vector<std::shared_ptr<const Config>> retired_configs_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread> workers_;
};

}  // namespace treeray
