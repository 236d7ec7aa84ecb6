#include "node/slot_placer.h"

#include <malloc.h>

#include <chrono>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"
#include "cluster/scene_wire.h"
#include "cluster/share_bytes.h"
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

// A placement stream to one child, opened before the first element
// arrives so that elements flow on while this slot still receives.
struct ChildStream {
  Slot slot = 0;  // 0: no such child
  std::string address;
  grpc::ClientContext ctx;
  wire::PlaceReply reply;
  std::unique_ptr<grpc::ClientWriter<wire::ElementBatch>> writer;
  bool finished = false;

  grpc::Status Finish() {
    finished = true;
    return writer->Finish();
  }
  // The child places nothing of a stream cut short.
  void Cancel() {
    if (writer == nullptr || finished) return;
    ctx.TryCancel();
    (void)Finish();
  }
};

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
  ChildStream children[2];
  auto cancel_all = [&children] {
    for (ChildStream& c : children) c.Cancel();
  };
  for (int side = 0; side < 2; ++side) {
    const Slot child = side == kLeftSide ? LeftSlot(cfg->slot) : RightSlot(cfg->slot);
    if (child > cfg->slot_count) continue;
    ChildStream& c = children[side];
    c.slot = child;
    c.address = cfg->peers[child - 1];
    wire::NodeService::Stub* stub = slot_.Peer(child);
    if (stub == nullptr) {
      cancel_all();
      return absl::FailedPreconditionError(
          absl::StrCat(where, "no channel to slot ", child, " at ", c.address));
    }
    AddClusterKey(c.ctx, cluster_key_());
    c.writer = stub->Place(&c.ctx, &c.reply);
  }
  // A child that stopped taking elements says why in its own status.
  int stopped = -1;
  auto child_error = [&](int side) {
    ChildStream& c = children[side];
    const grpc::Status st = c.Finish();
    cancel_all();
    return absl::Status(st.ok() ? absl::StatusCode::kInternal : ToAbsl(st).code(),
                        absl::StrCat(where, "slot ", c.slot, " at ", c.address, ": ",
                                     st.ok() ? "ended the stream early" : st.error_message()));
  };
  SlotPlacement placement({cfg->slot, cfg->slot_count, cfg->capacity, cfg->element_count,
                           cfg->materials.size(), cfg->split, ShareRoomBytes(slot_.memory_bytes())},
                          [&children, &stopped](int side, wire::ElementBatch&& batch) {
                            if (children[side].writer->Write(batch)) return true;
                            stopped = side;
                            return false;
                          });
  const auto t0 = std::chrono::steady_clock::now();
  auto since = [](std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  };
  wire::ElementBatch msg;
  while (next(&msg)) {
    if (absl::Status st = placement.Add(msg); !st.ok()) {
      if (stopped >= 0) return child_error(stopped);
      cancel_all();
      return At(where, st);
    }
  }
  const double receive_s = since(t0);
  // A sender that gave up (the coordinator's parse failed, a parent
  // died) leaves a part of a scene: nothing of it is placed or passed on.
  if (cancelled()) {
    cancel_all();
    return absl::CancelledError(where + "the sender cancelled; nothing placed");
  }
  if (cfg->slot == kRootSlot && placement.received() != cfg->element_count) {
    cancel_all();
    return absl::InvalidArgumentError(absl::StrCat(where, placement.received(),
                                                   " elements received, configured for ",
                                                   cfg->element_count, "; nothing placed"));
  }
  if (absl::Status st = placement.Finish(); !st.ok()) {
    if (stopped >= 0) return child_error(stopped);
    cancel_all();
    return At(where, st);
  }
  for (ChildStream& c : children)
    if (c.writer != nullptr) (void)c.writer->WritesDone();  // Finish below says how it went
  // The children build their geometry while this slot builds its own.
  std::shared_ptr<const SlotGeometry> geometry;
  absl::StatusOr<std::shared_ptr<EmbreeDevice>> device = slot_.Device();
  absl::Status built = device.status();
  if (built.ok()) {
    auto made = placement.Build(
        *device, ShadingContext{&cfg->materials, &cfg->lights, RenderSettings{}}, cfg->ray_reach);
    if (made.ok()) geometry = *std::move(made);
    built = made.status();
  }
  const double build_s = since(t0) - receive_s;
  absl::Status children_status;
  for (int side = 0; side < 2; ++side) {
    ChildStream& c = children[side];
    if (c.writer == nullptr) continue;
    const grpc::Status st = c.Finish();
    if (!st.ok() && children_status.ok())
      children_status = absl::Status(
          ToAbsl(st).code(),
          absl::StrCat(where, "slot ", c.slot, " at ", c.address, ": ", st.error_message()));
    if (st.ok())
      for (const wire::SlotSummary& s : c.reply.slots()) *reply.add_slots() = s;
  }
  if (slot_.options().log)
    LogF("treeray-node",
         "slot %u: placed: %llu elements streamed in %.2f s (%llu left, %llu right), kept %zu, "
         "built in %.2f s, children done at %.2f s\n",
         cfg->slot, static_cast<unsigned long long>(placement.received()), receive_s,
         static_cast<unsigned long long>(placement.sent(kLeftSide)),
         static_cast<unsigned long long>(placement.sent(kRightSide)),
         static_cast<size_t>(placement.received() - placement.sent(0) - placement.sent(1)), build_s,
         since(t0));
  if (!built.ok()) return absl::InternalError(where + std::string(built.message()));
  TR_RETURN_IF_ERROR(children_status);
  placement.Summarize(*reply.add_slots());
  TR_RETURN_IF_ERROR(slot_.CommitPlacement(cfg, placement.TakeState(), std::move(geometry), where));
  guard.placed = true;
  // The window's batches, the vertex map and the build's temporaries go
  // back to the system: a frame's strips are sized by what the node holds
  // after placement, and the next placement starts from it.
  malloc_trim(0);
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
