#include "node/in_process_nodes.h"

#include <algorithm>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/embree_device.h"

namespace treeray {

std::string InProcessNodes::Address(Slot k) { return absl::StrCat("inproc:", k); }

absl::StatusOr<std::unique_ptr<InProcessNodes>> InProcessNodes::Start(Slot n, int threads,
                                                                      uint64_t memory_bytes) {
  // One Embree device for all slots: one process, one thread arena.
  auto device = EmbreeDevice::Create();
  if (!device.ok()) return device.status();
  std::unique_ptr<InProcessNodes> out(new InProcessNodes());
  out->hosts_.resize(n + 1);
  out->servers_.resize(n + 1);
  auto* servers = &out->servers_;
  out->channels_ = [servers](const std::string& address) -> std::shared_ptr<grpc::Channel> {
    uint32_t k = 0;
    absl::string_view rest = address;
    if (!absl::ConsumePrefix(&rest, "inproc:") || !absl::SimpleAtoi(rest, &k) || k == 0 ||
        k >= servers->size() || !(*servers)[k])
      return nullptr;
    return (*servers)[k]->InProcessChannel(ClusterChannelArgs());
  };
  // Every slot gets `threads` workers: they sleep on their inbox when idle,
  // and the busiest slot (the root, which every ray visits) needs all the
  // cores. Sharing the threads out (one per slot at N = 7) was slower.
  for (Slot k = 1; k <= n; ++k) {
    NodeOptions options;
    options.threads = threads;
    options.memory_bytes = memory_bytes;
    options.channels = out->channels_;
    options.device = *device;
    out->hosts_[k] = std::make_unique<NodeServiceImpl>(options);
    grpc::ServerBuilder builder;
    builder.SetMaxReceiveMessageSize(kMaxMessageBytes);
    builder.RegisterService(out->hosts_[k].get());
    out->servers_[k] = builder.BuildAndStart();
    if (!out->servers_[k])
      return absl::InternalError(absl::StrCat("slot ", k, ": cannot start its in-process server"));
  }
  return out;
}

InProcessNodes::~InProcessNodes() {
  for (auto& s : servers_)
    if (s) s->Shutdown();
  for (auto& h : hosts_)
    if (h) h->Stop();
}

}  // namespace treeray
