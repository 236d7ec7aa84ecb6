#include "coordinator/frame_renderer.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/thread_pool.h"
#include "node/in_process_nodes.h"

namespace treeray {

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options) {
  if (options.nodes < 1) return absl::InvalidArgumentError("--nodes: must be >= 1");
  const Slot n = static_cast<Slot>(options.nodes);
  const int threads = options.threads > 0 ? options.threads : DefaultThreadCount();
  auto nodes = InProcessNodes::Start(n, threads);
  if (!nodes.ok()) return nodes.status();
  CoordinatorOptions co;
  co.nodes = n;
  co.capacity = options.capacity;
  co.channels = (*nodes)->channels();
  co.poll_interval = absl::Milliseconds(2);
  InProcessNodes* in_process = nodes->get();
  co.place_whole = [in_process](std::shared_ptr<const ElementStore> elements) {
    return in_process->host(kRootSlot).PlaceWhole(std::move(elements));
  };
  Coordinator coordinator(co);
  for (Slot k = 1; k <= n; ++k) {
    auto slot = coordinator.Register(InProcessNodes::Address(k), k);
    if (!slot.ok()) return slot.status();
  }
  coordinator.LoadScene(std::move(scene));
  FrameRequest request;
  request.mode = options.mode;
  if (options.progress)
    request.progress = [&options](uint64_t issued, uint64_t total, uint64_t) { options.progress(issued, total); };
  auto result = coordinator.RenderFrame(request);
  if (result.ok()) {
    result->stats.threads = threads;
    // Every slot measured this one process: its CPU is counted once.
    double cpu = 0;
    for (const SlotCounters& s : result->stats.per_slot) cpu = std::max(cpu, s.cpu_seconds);
    result->stats.cpu_seconds = cpu;
  }
  return result;
}

}  // namespace treeray
