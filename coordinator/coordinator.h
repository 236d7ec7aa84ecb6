// The cluster's coordinator: who hosts which slot, the loaded scene (kept,
// so that a node that restarts is refilled), placement through the nodes'
// own balancing, and a frame from start to the assembled image. The
// treeray-coordinator daemon serves it (CoordinatorServiceImpl); the
// embedded renderer calls it directly over in-process channels.
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/image.h"
#include "common/scene.h"
#include "coordinator/scene_source.h"
#include "node/node_host.h"
#include "node/peer_links.h"
#include "node/slot_node.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class Film;

struct CoordinatorOptions {
  Slot nodes = 1;
  uint64_t capacity = 0;  // elements per slot before balancing; 0 = ceil(E/N)
  ChannelFactory channels = TcpChannels();
  absl::Duration poll_interval = absl::Milliseconds(5);
  // A node that does not answer a poll in this long is taken for dead.
  absl::Duration rpc_deadline = absl::Seconds(3);
  // A frame that lost a node waits this long for a spare or for the node
  // to come back (treeray-coordinator --wait-for-node), then fails naming
  // the slot.
  absl::Duration wait_for_node = absl::Seconds(30);
  // Nodes a frame may lose before it gives up (each costs a re-run).
  int max_recoveries = 8;
  // A registered node not heard from (heartbeat) in this long shows as
  // such in the status; a spare that quiet is dropped. The daemon's nodes
  // register every 5 s; in-process nodes register once.
  absl::Duration heartbeat_timeout = absl::InfiniteDuration();
  bool log = false;
  // Keep a copy of the latest image (a pass's, a tile's) in activity():
  // for the web view only, which is what asks for it.
  bool keep_latest_image = false;
  // When set and the tree has one slot, placement hands the scene's
  // elements to the slot in this process instead of streaming them
  // (node/node_host.h PlaceWhole): nothing a one-slot layout does not need.
  // (Only for a scene whose elements are held: SceneSource::store.)
  std::function<absl::StatusOr<wire::PlaceReply>(std::shared_ptr<const ElementStore>)> place_whole;
};

// A progressive frame's image after one of its passes.
struct PassImage {
  int pass = 0, passes = 1;  // pass counts from 1
  int samples = 0;           // per pixel so far, of spp
  int spp = 0;
  double seconds = 0;        // since the frame's start
  const Image* image = nullptr;  // the samples so far, averaged
  // After a tile (FrameRequest::tiles): which, and its pixels; tile 0 = a
  // pass's end.
  int tile = 0, tiles = 1;
  uint32_t first_pixel = 0, pixel_count = 0;
};

// The part of a frame one run traces: samples [sample_first, +sample_count)
// of pixels [pixel_first, +pixel_count) (row-major); counts 0 = all.
struct FrameSlice {
  int sample_first = 0, sample_count = 0;
  uint32_t pixel_first = 0, pixel_count = 0;
  // When set: the scene version the slice must find loaded (the slices of
  // one frame all trace one scene).
  uint64_t scene_version = 0;
};

struct FrameRequest {
  int width = 0, height = 0, spp = 0;  // 0 = the scene's
  RecursionMode mode = RecursionMode::kAccumulate;
  // Progressive: spp in `passes` passes over the samples, `on_pass`
  // called after each (from the frame's thread); the last pass's image is
  // the one-pass frame's bit for bit (exact pixel sums). 1 = one pass.
  int passes = 1;
  std::function<void(const PassImage&)> on_pass;
  // Each pass in `tiles` strips of rows, run one after another: each
  // tile's pixels reach `on_tile` (with the image so far) as it ends.
  int tiles = 1;
  std::function<void(const PassImage&)> on_tile;
  // Called from the frame's thread at each poll.
  std::function<void(uint64_t pixels_issued, uint64_t pixels_total, uint64_t rays_traced)> progress;
  // Asked at each poll: true ends the frame (the client went away).
  std::function<bool()> cancelled;
  // What the frame survived, as it happens (a lost node, its refill).
  std::function<void(const std::string&)> event;
  absl::Duration wait_for_node = absl::ZeroDuration();  // 0 = the coordinator's
};

struct FrameStats {
  double setup_seconds = 0;        // placement (when needed) and frame start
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
};

struct FrameResult {
  Image image;
  FrameStats stats;
  // The frame's exact pixel sums (passes add them up).
  std::shared_ptr<const Film> sums;
};

// What a node's failed `step` means to the coordinator's caller: the
// node's own code travels on (its INVALID_ARGUMENT is the caller's bad
// input, exit 2 at the CLI), named by `where` ("slot 3 (host:port)"); a
// transport failure (UNAVAILABLE, DEADLINE_EXCEEDED) says it is unreachable.
absl::Status NodeStepError(const std::string& where, const std::string& step, const grpc::Status& st);

// What the coordinator did since it started, for /metrics and the web
// view: counts and seconds of frames, placements and edits, failures by
// step and code, and the latest frame's figures and image (a progressive
// frame's after each pass).
struct Activity {
  struct Step {
    uint64_t count = 0;
    double seconds = 0;
  };
  Step frames, placements, edits;
  double trace_seconds = 0;
  std::map<std::pair<std::string, std::string>, uint64_t> errors;  // (step, code)
  std::optional<FrameStats> last;  // the latest frame that ended
  std::shared_ptr<const Image> image;  // the latest image, whole or a pass's
  int pass = 0, passes = 0;            // of that image
  uint64_t image_version = 0;          // grows with each image
};

class Coordinator {
 public:
  explicit Coordinator(CoordinatorOptions options);

  Slot slot_count() const { return options_.nodes; }
  // A node at `address` joins as slot `wanted` (0 = the lowest free one,
  // or its own again). With every slot taken, a node that names none
  // becomes a spare (returns 0): a frame that loses a node takes it. A
  // slot that registers again (a restarted node) gets the scene again
  // before the next frame; registering again is the node's heartbeat.
  // `memory_bytes`: what the node may hold (0 = not said).
  absl::StatusOr<Slot> Register(const std::string& address, Slot wanted, uint64_t memory_bytes = 0);
  // Takes a validated scene; it is placed over the nodes at the next frame.
  // `origin`: what positions are made relative to (default: the camera).
  void LoadScene(Scene scene, std::optional<Vec3> origin = std::nullopt);
  // An uploaded scene, with a fingerprint of the bytes it came from.
  void LoadScene(std::shared_ptr<const SceneSource> scene, uint64_t fingerprint, wire::SceneInfo info);
  // What is held, when it came from exactly these bytes.
  std::optional<wire::SceneInfo> SceneWithFingerprint(uint64_t fingerprint) const;
  absl::StatusOr<FrameResult> RenderFrame(const FrameRequest& request);
  // Places the loaded scene over the nodes now when they do not hold it
  // (a frame does it anyway): edits after it go to the tree.
  absl::Status Place();
  // Applies an edit file to the loaded scene (README, "Edit files") and
  // to the tree the nodes hold, by the interval rules: only the slots
  // whose elements change rebuild. Waits for a frame in flight. A bad
  // edit fails whole, naming the operation and field, and changes
  // nothing. `files`: mesh files the edit's inserted objects name ("file"
  // string -> a path here; moved into the scene's folder).
  absl::StatusOr<wire::EditSummary> Edit(const std::string& edits_json, std::map<std::string, std::string> files);
  // Each slot's interval state and store check (NodeService.Inspect).
  absl::StatusOr<std::vector<wire::NodeStatus>> InspectSlots();
  uint64_t element_count() const;  // the loaded scene's, as edited
  wire::ClusterStatus Status();
  Activity activity() const;

 private:
  struct Member {
    std::string address;
    // Shared: a frame keeps the stubs it started with while a node
    // registers anew.
    std::shared_ptr<wire::NodeService::Stub> stub;
    uint64_t placed_version = 0;  // scene version it holds
    uint64_t memory_bytes = 0;
    absl::Time last_seen;  // its last registration (heartbeat)
  };
  absl::StatusOr<wire::EditSummary> ApplyEdit(const std::string& edits_json, std::map<std::string, std::string> files)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // RenderFrame under the frame lock: one pass, or `passes` of them.
  absl::StatusOr<FrameResult> RenderPasses(const FrameRequest& request) ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // One slice of a frame, re-run whole on the repaired tree when a node is lost.
  // `recoveries`: the frame's lost nodes so far (its slices share the
  // frame's --max-recoveries).
  absl::StatusOr<FrameResult> RenderSamples(const FrameRequest& request, const FrameSlice& slice, int* recoveries)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // One try at that on the members as they are.
  absl::StatusOr<FrameResult> TryFrame(const FrameRequest& request, const FrameSlice& slice)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // After a failed try: the slots whose node is gone (unreachable, or
  // back but empty), each with the address it had. None = the failure was
  // not a lost node.
  std::vector<std::pair<Slot, std::string>> LostSlots() ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // Gives lost slot `k` a node (a spare, or its own returned) within
  // `wait`, and says which; fails naming the slot.
  absl::StatusOr<std::string> ReplaceNode(Slot k, const std::string& lost_address, absl::Duration wait)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // Spares not heard from within the heartbeat timeout are gone (with
  // their channels).
  void DropQuietSpares(absl::Time now) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status CheckMembers() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  absl::Status PlaceScene() ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // The steps of a frame, in order. Placement when a node lacks the scene
  // (`need_place`, or a node that restarted empty):
  absl::Status EnsurePlaced(const std::vector<wire::NodeService::Stub*>& stubs, bool need_place)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // The camera's node: the deepest slot whose subtree box holds the eye
  // (camera-relative: the origin until an edit moves the camera).
  Slot CameraSlot(const Vec3& eye) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(frame_mu_);
  // Every other node at once, then the camera's.
  absl::Status StartEverywhere(const std::vector<wire::NodeService::Stub*>& stubs, const wire::FrameSetup& setup,
                               Slot camera_slot);
  // Polls every node at once until the frame is over (the double count),
  // reporting progress; fails on a dead node, a node's error or a cancel.
  absl::Status AwaitFrameEnd(const std::vector<wire::NodeService::Stub*>& stubs, uint64_t frame, Slot camera_slot,
                             uint64_t pixels_total, const FrameRequest& request);
  // Each node's pixel sums into `film`, its counters and traffic into `stats`.
  absl::Status CollectFrames(const std::vector<wire::NodeService::Stub*>& stubs, uint64_t frame,
                             uint64_t pixels_total, Film& film, FrameStats& stats, double* first_pixel);
  std::string Where(Slot k) const;  // "slot 3 (10.0.0.4:7000)"
  // What a node's failed `step` means here, naming the slot and keeping
  // the node's status code.
  absl::Status NodeError(Slot k, const std::string& step, const grpc::Status& st) const;
  std::vector<std::unique_ptr<grpc::ClientContext>> Contexts(size_t count, absl::Duration deadline) const;
  std::unique_ptr<grpc::ClientContext> Context(absl::Duration deadline) const;

  const CoordinatorOptions options_;
  // Records a step's end (and an image) in activity_.
  void Record(const char* step, const absl::Status& status, double seconds, const FrameResult* frame = nullptr);
  void RecordImage(const Image& image, int pass, int passes);
  mutable absl::Mutex activity_mu_;
  Activity activity_ ABSL_GUARDED_BY(activity_mu_);

  mutable absl::Mutex mu_;     // membership and scene
  std::vector<Member> members_ ABSL_GUARDED_BY(mu_);  // index = slot - 1
  std::vector<Member> spares_ ABSL_GUARDED_BY(mu_);   // in the order they came
  std::shared_ptr<const SceneSource> scene_ ABSL_GUARDED_BY(mu_);
  uint64_t scene_version_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t fingerprint_ ABSL_GUARDED_BY(mu_) = 0;  // 0 = not from an upload
  wire::SceneInfo scene_info_ ABSL_GUARDED_BY(mu_);
  absl::Mutex frame_mu_;  // one frame (or placement) at a time
  uint64_t frame_id_ ABSL_GUARDED_BY(frame_mu_) = 0;
  // After placement: each slot's routing box, subtree box and count.
  std::vector<Box> c_boxes_ ABSL_GUARDED_BY(frame_mu_);
  std::vector<Box> subtree_boxes_ ABSL_GUARDED_BY(frame_mu_);
  std::vector<uint64_t> counts_ ABSL_GUARDED_BY(frame_mu_);
  uint64_t capacity_ ABSL_GUARDED_BY(frame_mu_) = 0;
  double configured_reach_ ABSL_GUARDED_BY(frame_mu_) = 0;  // what the nodes' margins allow
  uint64_t edit_key_ ABSL_GUARDED_BY(frame_mu_) = 0;        // the placement's (NodeConfig.edit_key)
};

// The CoordinatorService over a Coordinator: registration, scene upload
// (into a private folder, then loaded and validated), render with a stream
// of progress and tiles, status.
struct ServiceOptions {
  // When set, every call but the health service's must carry it
  // ("authorization: Bearer TOKEN"); a node may show its certificate instead.
  std::string token;
  bool tls = false;  // the port is TLS: Register then asks for a node's certificate
  uint64_t max_upload_bytes = uint64_t{8} << 30;  // a scene upload's files together
  int max_renders = 4;                            // running or waiting at once
};

class CoordinatorServiceImpl final : public wire::CoordinatorService::Service {
 public:
  explicit CoordinatorServiceImpl(Coordinator* coordinator, ServiceOptions options = {})
      : coordinator_(coordinator), options_(std::move(options)) {}
  grpc::Status Register(grpc::ServerContext*, const wire::RegisterRequest* request,
                        wire::RegisterReply* reply) override;
  grpc::Status UploadScene(grpc::ServerContext*, grpc::ServerReader<wire::FileChunk>* reader,
                           wire::SceneInfo* info) override;
  grpc::Status Render(grpc::ServerContext*, const wire::RenderRequest* request,
                      grpc::ServerWriter<wire::RenderUpdate>* writer) override;
  grpc::Status Status(grpc::ServerContext*, const wire::Empty*, wire::ClusterStatus* status) override;
  grpc::Status EditScene(grpc::ServerContext*, grpc::ServerReader<wire::FileChunk>* reader,
                         wire::EditSummary* summary) override;
  grpc::Status InspectTree(grpc::ServerContext*, const wire::Empty*, wire::TreeInspection* out) override;

 private:
  // OK when the caller may make call `what`: it sent the token, or (for a
  // node's Register, `node_call`) showed a certificate from the CA.
  grpc::Status Authorize(grpc::ServerContext* ctx, const char* what, bool node_call) const;
  Coordinator* coordinator_;
  const ServiceOptions options_;
  std::atomic<int> renders_{0};  // running or waiting
};

// A frame's statistics as sent to a remote CLI, and back.
void ToWire(const FrameStats& s, wire::FrameSummary& out);
FrameStats FromWire(const wire::FrameSummary& in);

}  // namespace treeray
