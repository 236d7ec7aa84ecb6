// The NodeService of one node: checks each caller (the cluster's token or
// certificate, and the coordinator's key on the calls that change the
// slot's share), counts each step for /metrics, and converts statuses at
// this edge; the slot (slot_host.h), its placement (slot_placer.h) and its
// edits (slot_editor.h) do the work. The treeray-node daemon serves it
// over TCP, the embedded renderer over in-process channels; the code is one.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "node/node_metrics.h"
#include "node/slot_copier.h"
#include "node/slot_editor.h"
#include "node/slot_host.h"
#include "node/slot_placer.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

// Exchange (the ray streams) runs on gRPC's callback API, the control
// calls on the sync one.
class NodeServiceImpl final
    : public wire::NodeService::WithCallbackMethod_Exchange<wire::NodeService::Service> {
 public:
  explicit NodeServiceImpl(NodeOptions options);
  NodeServiceImpl(const NodeServiceImpl&) = delete;
  NodeServiceImpl& operator=(const NodeServiceImpl&) = delete;

  // Ends any frame and joins the workers; RPCs after it fail.
  void Stop() { slot_.Stop(); }
  SlotHost& slot() { return slot_; }

  // The key of the coordinator this node serves (learnt when it registers;
  // set directly in the embedded renderer). Configure and Place must carry
  // it; until it is set they are refused.
  void TrustCoordinator(uint64_t key) { cluster_key_.store(key); }
  // Configure's work, for a caller in this process that is trusted already.
  grpc::Status ConfigureSlot(const wire::NodeConfig& config);
  // Place for a tree of one slot in this process (the embedded default at
  // N = 1): the slot keeps `elements` as they are, shared, not streamed.
  absl::StatusOr<wire::PlaceReply> PlaceWhole(std::shared_ptr<const ElementStore> elements) {
    return placer_.PlaceWhole(std::move(elements));
  }
  // What it counted since it started, as Prometheus text (/metrics).
  std::string MetricsText() { return metrics_.Text(slot_.Gauges()); }

  grpc::Status Configure(grpc::ServerContext*, const wire::NodeConfig* config,
                         wire::Empty*) override;
  grpc::Status Place(grpc::ServerContext*, grpc::ServerReader<wire::ElementBatch>* reader,
                     wire::PlaceReply* reply) override;
  grpc::Status StartFrame(grpc::ServerContext*, const wire::FrameSetup* setup,
                          wire::Empty*) override;
  grpc::Status Poll(grpc::ServerContext*, const wire::FrameQuery* query,
                    wire::FrameState* state) override;
  grpc::Status CollectFrame(grpc::ServerContext*, const wire::FrameQuery* query,
                            grpc::ServerWriter<wire::FrameOutput>* writer) override;
  grpc::Status AbortFrame(grpc::ServerContext*, const wire::FrameQuery* query,
                          wire::Empty*) override;
  grpc::Status GetStatus(grpc::ServerContext*, const wire::Empty*,
                         wire::NodeStatus* status) override;
  grpc::Status Inspect(grpc::ServerContext*, const wire::Empty*, wire::NodeStatus* status) override;
  grpc::Status Edit(grpc::ServerContext*, const wire::EditBatch* batch,
                    wire::EditReply* reply) override;
  grpc::Status Extreme(grpc::ServerContext*, const wire::ExtremeRequest* request,
                       wire::ExtremeReply* reply) override;
  grpc::ServerReadReactor<wire::RayBatch>* Exchange(grpc::CallbackServerContext*,
                                                    wire::ExchangeSummary* summary) override;
  grpc::Status TakeCopies(grpc::ServerContext*, grpc::ServerReader<wire::CopyBatch>* reader,
                          wire::CopyReply* reply) override;
  grpc::Status ReadSet(grpc::ServerContext*, const wire::SetRequest* request,
                       grpc::ServerWriter<wire::CopyBatch>* writer) override;
  grpc::Status NeedTextures(grpc::ServerContext*, const wire::TextureQuery* query,
                            wire::TextureNeeds* needs) override;
  grpc::Status PutTextures(grpc::ServerContext*, grpc::ServerReader<wire::TextureChunk>* reader,
                           wire::TextureNeeds* needs) override;

 private:
  // OK when the call may go on (CheckCaller with the node's token).
  grpc::Status Admit(const grpc::ServerContextBase& ctx, const char* what) const;

  std::atomic<uint64_t> cluster_key_{0};
  SlotHost slot_;
  SlotPlacer placer_;
  SlotCopier copier_;
  SlotEditor editor_;
  NodeMetrics metrics_;
};

}  // namespace treeray
