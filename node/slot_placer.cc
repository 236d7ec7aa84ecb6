#include "node/slot_placer.h"

#include <chrono>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"
#include "cluster/scene_wire.h"
#include "cluster/transport.h"
#include "common/log_line.h"
#include "common/status_macros.h"
#include "node/placement.h"

namespace treeray {
namespace {

// Gives the claim back on every return but the one that placed.
template <typename Release>
struct ClaimGuard {
  Release release;
  bool placed = false;
  ~ClaimGuard() {
    if (!placed) release();
  }
};
template <typename Release>
ClaimGuard(Release) -> ClaimGuard<Release>;

// What a child's placement came back with.
struct ChildCall {
  Slot slot = 0;
  grpc::Status status;
  wire::PlaceReply reply;
};

// Streams each child's share to it, one thread a child (joined by the caller).
std::vector<std::thread> SendShares(SlotHost& slot, SlotPlacement& placement, Slot self,
                                    uint64_t cluster_key, ChildCall (&calls)[2]) {
  std::vector<std::thread> senders;
  for (int side = 0; side < 2; ++side) {
    if (!placement.HasChild(side)) continue;
    const Slot child = side == kLeftSide ? LeftSlot(self) : RightSlot(self);
    calls[side].slot = child;
    senders.emplace_back([&slot, &calls, &placement, side, child, cluster_key] {
      wire::NodeService::Stub* stub = slot.Peer(child);
      if (stub == nullptr) {
        calls[side].status = grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no channel");
        return;
      }
      grpc::ClientContext ctx;
      AddClusterKey(ctx, cluster_key);
      auto writer = stub->Place(&ctx, &calls[side].reply);
      placement.ForEachChildBatch(side, kElementsPerBatch, [&writer](const wire::ElementBatch& b) {
        return writer->Write(b);
      });
      writer->WritesDone();
      calls[side].status = writer->Finish();
    });
  }
  return senders;
}

// `st`'s code, its message after `where`.
absl::Status At(const std::string& where, const absl::Status& st) {
  return absl::Status(st.code(), where + std::string(st.message()));
}

}  // namespace

absl::Status SlotPlacer::Place(const std::function<bool(wire::ElementBatch*)>& next,
                               const std::function<bool()>& cancelled, wire::PlaceReply& reply) {
  TR_ASSIGN_OR_RETURN(const std::shared_ptr<const SlotHost::Config> cfg, slot_.ClaimPlacement());
  ClaimGuard guard{[this, cfg] { slot_.ReleasePlacement(cfg); }};
  const std::string where = absl::StrCat("slot ", cfg->slot, ": place: ");
  SlotPlacement placement({cfg->slot, cfg->slot_count, cfg->capacity, cfg->element_count,
                           cfg->materials.size(), slot_.memory_bytes()});
  const auto t0 = std::chrono::steady_clock::now();
  auto since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  wire::ElementBatch msg;
  uint64_t received = 0;
  while (next(&msg)) {
    received += msg.count();
    if (absl::Status st = placement.Add(std::move(msg)); !st.ok()) return At(where, st);
  }
  const double receive_s = since(t0);
  // A sender that gave up (the coordinator's parse failed, a parent
  // died) leaves a part of a scene: nothing of it is placed or passed on.
  if (cancelled()) return absl::CancelledError(where + "the sender cancelled; nothing placed");
  if (cfg->slot == kRootSlot && received != cfg->element_count)
    return absl::InvalidArgumentError(absl::StrCat(where, received,
                                                   " elements received, configured for ",
                                                   cfg->element_count, "; nothing placed"));
  if (absl::Status st = placement.Balance(); !st.ok()) return At(where, st);
  const double balance_s = since(t0) - receive_s;

  // The children's shares go down while this slot builds its geometry.
  ChildCall calls[2];
  std::vector<std::thread> senders = SendShares(slot_, placement, cfg->slot, cluster_key_(), calls);
  std::shared_ptr<const SlotGeometry> geometry;
  absl::StatusOr<std::shared_ptr<EmbreeDevice>> device = slot_.Device();
  absl::Status built = device.status();
  if (built.ok()) {
    auto made = placement.Build(
        *device, ShadingContext{&cfg->materials, &cfg->lights, RenderSettings{}}, cfg->ray_reach);
    if (made.ok()) geometry = *std::move(made);
    built = made.status();
  }
  const double build_s = since(t0) - receive_s - balance_s;
  for (std::thread& t : senders) t.join();
  if (slot_.options().log)
    LogF("treeray-node",
         "slot %u: placed: %llu elements received in %.2f s, balanced in %.2f s, built in "
         "%.2f s, children done at %.2f s\n",
         cfg->slot, static_cast<unsigned long long>(received), receive_s, balance_s, build_s,
         since(t0));
  if (!built.ok()) return absl::InternalError(where + std::string(built.message()));
  for (const ChildCall& call : calls) {
    if (call.slot == 0) continue;
    if (!call.status.ok())
      return absl::Status(ToAbsl(call.status).code(),
                          absl::StrCat(where, "slot ", call.slot, " at ", cfg->peers[call.slot - 1],
                                       ": ", call.status.error_message()));
    for (const wire::SlotSummary& s : call.reply.slots()) *reply.add_slots() = s;
  }
  placement.Summarize(*reply.add_slots());
  TR_RETURN_IF_ERROR(slot_.CommitPlacement(cfg, placement.TakeState(), std::move(geometry), where));
  guard.placed = true;
  return absl::OkStatus();
}

absl::StatusOr<wire::PlaceReply> SlotPlacer::PlaceWhole(
    std::shared_ptr<const ElementStore> elements) {
  TR_ASSIGN_OR_RETURN(const std::shared_ptr<const SlotHost::Config> cfg, slot_.ClaimPlacement());
  ClaimGuard guard{[this, cfg] { slot_.ReleasePlacement(cfg); }};
  const std::string where = absl::StrCat("slot ", cfg->slot, ": place: ");
  if (cfg->slot_count != 1 || cfg->slot != kRootSlot)
    return absl::FailedPreconditionError(where +
                                         "a whole scene is kept only by a tree of one slot");
  if (elements->size() != cfg->element_count)
    return absl::InvalidArgumentError(
        absl::StrCat(where, elements->size(), " elements, configured for ", cfg->element_count));
  TR_ASSIGN_OR_RETURN(std::shared_ptr<EmbreeDevice> device, slot_.Device());
  wire::PlaceReply reply;
  auto proc =
      SlotPlacement::KeepWhole(std::move(elements), cfg->materials.size(), device,
                               ShadingContext{&cfg->materials, &cfg->lights, RenderSettings{}},
                               cfg->ray_reach, *reply.add_slots());
  if (!proc.ok())
    return absl::Status(proc.status().code(), where + std::string(proc.status().message()));
  // The slot's interval state stays empty: with no children there is
  // nothing to balance, and its summary is in the reply.
  TR_RETURN_IF_ERROR(slot_.CommitPlacement(cfg, nullptr, *std::move(proc), where));
  guard.placed = true;
  return reply;
}

}  // namespace treeray
