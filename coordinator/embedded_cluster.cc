#include "coordinator/embedded_cluster.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "common/thread_pool.h"
#include "coordinator/node_calls.h"
#include "node/in_process_nodes.h"

namespace treeray {

absl::StatusOr<std::unique_ptr<EmbeddedCluster>> EmbeddedCluster::Start(
    const RenderOptions& options) {
  if (options.nodes < 1) return absl::InvalidArgumentError("--nodes: must be >= 1");
  std::unique_ptr<EmbeddedCluster> c(new EmbeddedCluster());
  c->options_ = options;
  const Slot n = static_cast<Slot>(options.nodes);
  c->threads_ = options.threads > 0 ? options.threads : DefaultThreadCount();
  auto nodes = InProcessNodes::Start(n, c->threads_);
  if (!nodes.ok()) return nodes.status();
  c->nodes_ = *std::move(nodes);
  CoordinatorOptions co;
  co.nodes = n;
  co.capacity = options.capacity;
  co.copies = options.copies;
  co.whole_copy_bytes = options.whole_copy_bytes;
  co.balance_min_gain = options.balance_min_gain;
  co.spread_primaries = options.spread_primaries;
  co.channels = c->nodes_->channels();
  co.poll_interval = absl::Milliseconds(2);
  InProcessNodes* in_process = c->nodes_.get();
  co.place_whole = [in_process](std::shared_ptr<const ElementStore> elements) {
    return in_process->host(kRootSlot).PlaceWhole(std::move(elements));
  };
  c->coordinator_ = std::make_unique<Coordinator>(co);
  for (Slot k = 1; k <= n; ++k) {
    auto slot = c->coordinator_->Register(InProcessNodes::Address(k), k);
    if (!slot.ok()) return slot.status();
    in_process->host(k).TrustCoordinator(c->coordinator_->cluster_key());
  }
  return c;
}

// The coordinator goes first: it holds channels to the nodes.
EmbeddedCluster::~EmbeddedCluster() { coordinator_.reset(); }

absl::StatusOr<FrameResult> EmbeddedCluster::Render(const FrameRequest& base) {
  FrameRequest request = base;
  request.mode = options_.mode;
  if (request.passes == 1 && !request.on_pass) {
    request.passes = options_.passes;
    request.on_pass = options_.on_pass;
  }
  if (request.tiles == 1 && !request.on_tile) {
    request.tiles = options_.tiles;
    request.on_tile = options_.on_tile;
  }
  if (!request.on_rows && request.passes == 1 && request.tiles == 1)
    request.on_rows = options_.on_rows;
  if (options_.progress && !request.progress)
    request.progress = [this](uint64_t issued, uint64_t total, uint64_t) {
      options_.progress(issued, total);
    };
  auto result = coordinator_->RenderFrame(request);
  if (result.ok()) {
    result->stats.threads = threads_;
    // Every slot measured this one process: its CPU is counted once.
    double cpu = 0;
    for (const SlotCounters& s : result->stats.per_slot) cpu = std::max(cpu, s.cpu_seconds);
    result->stats.cpu_seconds = cpu;
  }
  return result;
}

absl::StatusOr<FrameResult> RenderFrame(Scene scene, const RenderOptions& options) {
  auto cluster = EmbeddedCluster::Start(options);
  if (!cluster.ok()) return cluster.status();
  (*cluster)->coordinator().LoadScene(std::move(scene), options.origin);
  BalanceReport balance;
  const auto t0 = Clock::now();
  for (int r = 0; r < options.balance_rounds; ++r) {
    FrameRequest probe;
    probe.spp = 1;
    probe.mode = options.mode;
    probe.balance_work = true;
    probe.on_rows = [](const ImageRows&) { return absl::OkStatus(); };  // strips, nothing kept
    TR_ASSIGN_OR_RETURN(const FrameResult p, (*cluster)->coordinator().RenderFrame(probe));
    if (r == 0) balance.first_speedup = ModelledSpeedup(p.stats);
    ++balance.probes;
    if (!p.placed_by_work) break;
    ++balance.placements;
  }
  balance.seconds = SecondsSince(t0);
  auto result = (*cluster)->Render();
  if (result.ok()) result->balance = balance;
  return result;
}

}  // namespace treeray
