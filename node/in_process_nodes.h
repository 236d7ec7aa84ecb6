// N NodeServiceImpls in this process, each serving its NodeService on its own
// in-process gRPC server, and the ChannelFactory that reaches slot K at
// "inproc:K": the embedded default's cluster, and the tests'.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "node/node_service.h"

namespace treeray {

class InProcessNodes {
 public:
  // n slots with `threads` workers each; `memory_bytes` each slot's
  // --memory (0: the machine's).
  static absl::StatusOr<std::unique_ptr<InProcessNodes>> Start(Slot n, int threads,
                                                               uint64_t memory_bytes = 0);
  ~InProcessNodes();  // shuts the servers down, then stops the hosts

  static std::string Address(Slot k);  // "inproc:K"
  const ChannelFactory& channels() const { return channels_; }
  NodeServiceImpl& host(Slot k) { return *hosts_[k]; }
  // Every host serves the coordinator with `key` (NodeServiceImpl::TrustCoordinator).
  void TrustCoordinator(uint64_t key) {
    for (size_t k = 1; k < hosts_.size(); ++k) hosts_[k]->TrustCoordinator(key);
  }

 private:
  InProcessNodes() = default;
  std::vector<std::unique_ptr<NodeServiceImpl>> hosts_;  // index = slot
  std::vector<std::unique_ptr<grpc::Server>> servers_;
  ChannelFactory channels_;
};

}  // namespace treeray
