#include "coordinator/frame_renderer.h"

#include <memory>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/embree_device.h"
#include "common/thread_pool.h"
#include "node/node_host.h"

namespace treeray {

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options) {
  if (options.nodes < 1) return absl::InvalidArgumentError("--nodes: must be >= 1");
  const Slot n = static_cast<Slot>(options.nodes);
  // One Embree device for all slots: one process, one thread arena.
  auto device = EmbreeDevice::Create();
  if (!device.ok()) return device.status();
  std::vector<std::unique_ptr<NodeHost>> hosts(n + 1);
  std::vector<std::unique_ptr<grpc::Server>> servers(n + 1);
  // "inproc:K" is slot K's in-process server.
  ChannelFactory channels = [&servers](const std::string& address) -> std::shared_ptr<grpc::Channel> {
    uint32_t k = 0;
    absl::string_view rest = address;
    if (!absl::ConsumePrefix(&rest, "inproc:") || !absl::SimpleAtoi(rest, &k) || k == 0 || k >= servers.size() ||
        !servers[k])
      return nullptr;
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(64 << 20);
    return servers[k]->InProcessChannel(args);
  };
  struct Shutdown {
    std::vector<std::unique_ptr<NodeHost>>& hosts;
    std::vector<std::unique_ptr<grpc::Server>>& servers;
    ~Shutdown() {
      for (auto& s : servers)
        if (s) s->Shutdown();
      for (auto& h : hosts)
        if (h) h->Stop();
    }
  } shutdown{hosts, servers};
  const int threads = options.threads > 0 ? options.threads : DefaultThreadCount();
  for (Slot k = 1; k <= n; ++k) {
    NodeOptions node_options;
    node_options.threads = threads;
    node_options.channels = channels;
    node_options.device = *device;
    hosts[k] = std::make_unique<NodeHost>(node_options);
    grpc::ServerBuilder builder;
    builder.SetMaxReceiveMessageSize(64 << 20);
    builder.RegisterService(hosts[k].get());
    servers[k] = builder.BuildAndStart();
    if (!servers[k]) return absl::InternalError(absl::StrCat("slot ", k, ": cannot start its in-process server"));
  }
  CoordinatorOptions co;
  co.nodes = n;
  co.capacity = options.capacity;
  co.channels = channels;
  co.poll_interval = absl::Milliseconds(2);
  Coordinator coordinator(co);
  for (Slot k = 1; k <= n; ++k) {
    auto slot = coordinator.Register(absl::StrCat("inproc:", k), k);
    if (!slot.ok()) return slot.status();
  }
  coordinator.LoadScene(std::move(scene));
  FrameRequest request;
  request.mode = options.mode;
  if (options.progress)
    request.progress = [&options](uint64_t issued, uint64_t total, uint64_t) { options.progress(issued, total); };
  auto result = coordinator.RenderFrame(request);
  if (result.ok()) result->stats.threads = threads;
  return result;
}

}  // namespace treeray
