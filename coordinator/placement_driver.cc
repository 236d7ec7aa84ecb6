#include "coordinator/placement_driver.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "absl/strings/str_cat.h"
#include "cluster/scene_wire.h"
#include "cluster/share_bytes.h"
#include "cluster/transport.h"
#include "common/interval_tree.h"
#include "common/log_line.h"
#include "common/placement_plan.h"
#include "common/status_macros.h"
#include "coordinator/copies_sender.h"
#include "coordinator/node_calls.h"
#include "coordinator/texture_sender.h"

namespace treeray {

absl::Status PlacementDriver::CheckReady() const {
  TR_RETURN_IF_ERROR(members_.CheckRegistered());
  if (!scene_.Get().source) return absl::FailedPreconditionError("no scene is loaded");
  return absl::OkStatus();
}

absl::Status PlacementDriver::EnsurePlaced(const std::vector<wire::NodeService::Stub*>& stubs,
                                           bool need_place, TreeLayout& layout) {
  const Slot n = options_.nodes;
  // A node that restarted under the same address holds nothing: ask.
  for (Slot k = 1; k <= n && !need_place; ++k) {
    wire::NodeStatus st;
    auto ctx = CallContext(options_.rpc_deadline);
    const grpc::Status rpc = stubs[k - 1]->GetStatus(ctx.get(), wire::Empty(), &st);
    if (!rpc.ok()) return members_.NodeError(k, "status", rpc);
    need_place |= st.scene_version() != scene_.version();
  }
  if (need_place) {
    const auto t0 = Clock::now();
    const absl::Status placed = Place(layout);
    activity_.Record("placement", placed, SecondsSince(t0));
    TR_RETURN_IF_ERROR(placed);
  }
  return absl::OkStatus();
}

absl::Status PlacementDriver::CheckFits(uint64_t elements,
                                        const std::vector<Member>& members) const {
  uint64_t memory = 0;  // what the nodes' shares may take together
  bool all_said = true;
  for (const Member& m : members) {
    memory += ShareRoomBytes(std::min<uint64_t>(m.memory_bytes, uint64_t{1} << 56));  // no overflow
    all_said &= m.memory_bytes > 0;
  }
  // A scene the whole cluster cannot keep fails before anything moves;
  // one that fits in sum but not where balancing puts it fails at the slot
  // that cannot hold its share, naming it.
  if (all_said && elements > memory / kKeptBytesPerElement) {
    const uint64_t need = elements * kKeptBytesPerElement;
    return absl::ResourceExhaustedError(absl::StrCat(
        "place: the scene does not fit the cluster: ", elements, " elements need about ", need,
        " bytes (", kKeptBytesPerElement, " per element); its ", members.size(), " nodes have ",
        memory, " for them together (their --memory less each one's placement window and ",
        kSlotFixedBytes, " fixed): ", need - memory, " bytes short"));
  }
  return absl::OkStatus();
}

absl::Status PlacementDriver::CheckShares(const PlacementPlan& plan,
                                          const std::vector<Member>& members) const {
  for (Slot k = 1; k <= plan.slot_count(); ++k) {
    const uint64_t memory = members[k - 1].memory_bytes;
    if (memory == 0) continue;  // the node did not say
    const uint64_t window = PlacementWindowBytes(memory);
    const uint64_t has = ShareRoomBytes(memory);
    const uint64_t share = plan.expected_share(k);
    if (share <= has / kKeptBytesPerElement) continue;
    const uint64_t need = share * kKeptBytesPerElement;
    return absl::ResourceExhaustedError(absl::StrCat(
        "place: ", members_.Where(k), " does not fit its share: about ", share,
        " elements need about ", need, " bytes (", kKeptBytesPerElement, " per element); it has ",
        has, " for them (--memory ", memory, " less the placement window ", window, " and ",
        kSlotFixedBytes, " fixed): ", need - has, " bytes short"));
  }
  return absl::OkStatus();
}

absl::Status PlacementDriver::ConfigureSlots(const SceneSource& source, uint64_t version,
                                             const std::vector<Member>& members,
                                             const PlacementPlan* plan, TreeLayout& layout) {
  const Slot n = options_.nodes;
  const Scene& scene = source.scene();
  const uint64_t elements = source.element_count();
  wire::NodeConfig config;
  config.set_slot_count(n);
  config.set_capacity(layout.capacity);
  for (const Member& m : members) config.add_peers(m.address);
  for (const Material& m : scene.materials) ToWire(m, *config.add_materials());
  for (const Light& l : scene.lights) ToWire(l, *config.add_lights());
  config.set_element_count(static_cast<uint32_t>(elements));
  config.set_scene_version(version);
  config.set_texture_count(static_cast<uint32_t>(scene.textures.size()));
  // Twice the scene's reach: edits that move geometry a little further
  // out (or the camera) keep the nodes' float margins valid without a
  // placement (Edit places again past it).
  layout.configured_reach = 2 * source.ray_reach();
  config.set_ray_reach(layout.configured_reach);
  layout.edit_key = RandomKey();
  config.set_edit_key(layout.edit_key);
  for (Slot k = 1; k <= n; ++k) {
    config.set_slot(k);
    if (plan != nullptr && LeftSlot(k) <= n) {
      config.mutable_split()->set_left_below(plan->split(k).left_below);
      config.mutable_split()->set_right_above(plan->split(k).right_above);
    } else {
      config.clear_split();
    }
    wire::Empty empty;
    auto ctx = CallContext(options_.rpc_deadline);
    AddClusterKey(*ctx, cluster_key_);
    const grpc::Status st = members[k - 1].stub->Configure(ctx.get(), config, &empty);
    if (!st.ok()) return members_.NodeError(k, "configure", st);
  }
  return absl::OkStatus();
}

absl::Status PlacementDriver::StreamToRoot(const SceneSource& source, wire::NodeService::Stub& root,
                                           wire::PlaceReply& reply) {
  auto ctx = CallContext(absl::Minutes(30));
  AddClusterKey(*ctx, cluster_key_);
  auto writer = root.Place(ctx.get(), &reply);
  ElementBatchWriter batch;
  bool write_failed = false;
  const absl::Status read = source.ForEachElement([&](ElementId id, const Element& e) {
    batch.Add(id, e);
    if (batch.count() >= kElementsPerBatch && !writer->Write(batch.Take())) {
      write_failed = true;
      return absl::UnavailableError("place: the root stopped taking elements");
    }
    return absl::OkStatus();
  });
  if (write_failed) {
    // The root ended the stream: its own words say why (a share that
    // does not fit names the slot, what it needs and what it has).
    const grpc::Status st = writer->Finish();
    if (!st.ok()) return members_.NodeError(1, "place", st);
    return read;
  }
  if (!read.ok()) {
    // The root must not keep a part of the scene: the stream is cut.
    ctx->TryCancel();
    (void)writer->Finish();
    return read;
  }
  if (batch.count() > 0) writer->Write(batch.Take());
  writer->WritesDone();
  const grpc::Status st = writer->Finish();
  if (!st.ok()) return members_.NodeError(1, "place", st);
  return absl::OkStatus();
}

absl::Status PlacementDriver::TakeSummaries(const wire::PlaceReply& reply,
                                            TreeLayout& layout) const {
  const Slot n = options_.nodes;
  layout.Reset(n);
  std::vector<char> seen(n + 1, 0);
  for (const wire::SlotSummary& s : reply.slots()) {
    if (s.slot() < 1 || s.slot() > n || seen[s.slot()])
      return absl::InternalError(absl::StrCat("place: bad summary for slot ", s.slot()));
    seen[s.slot()] = 1;
    TR_RETURN_IF_ERROR(layout.Update(s, n));
  }
  for (Slot k = 1; k <= n; ++k)
    if (!seen[k])
      return absl::InternalError(absl::StrCat("place: ", members_.Where(k), " did not report"));
  return absl::OkStatus();
}

absl::Status PlacementDriver::Place(TreeLayout& layout) { return PlaceWith(nullptr, layout); }

absl::Status PlacementDriver::PlaceWith(const PlacementPlan* given, TreeLayout& layout) {
  const HeldScene::Snapshot held = scene_.Get();
  const std::vector<Member> members = members_.Members();
  const SceneSource& source = *held.source;
  const uint64_t elements = source.element_count();
  TR_RETURN_IF_ERROR(CheckFits(elements, members));
  layout.capacity = BaseCapacity(elements);
  // A tree of one slot keeps everything: it needs no boundaries.
  std::optional<PlacementPlan> plan;
  std::shared_ptr<const BoxSample> sample;
  if (options_.nodes > 1) {
    TR_ASSIGN_OR_RETURN(sample, source.Sample());
    plan = given != nullptr ? *given
                            : PlacementPlan::FromSample(*sample, options_.nodes, layout.capacity);
    TR_RETURN_IF_ERROR(CheckShares(*plan, members));
    // A plan weighed by work leaves more than the capacity on some slots:
    // the nodes' balancing must not settle it back down.
    for (Slot k = 1; given != nullptr && LeftSlot(k) <= options_.nodes; ++k)
      layout.capacity = std::max(layout.capacity, plan->expected_share(k));
  }
  std::vector<std::shared_ptr<wire::NodeService::Stub>> stubs;
  for (const Member& m : members) stubs.push_back(m.stub);
  // Until every slot has its share again, no node counts as placed: a
  // placement that fails half way is redone by the next frame.
  members_.MarkPlaced(stubs, 0);
  TR_RETURN_IF_ERROR(
      ConfigureSlots(source, held.version, members, plan ? &*plan : nullptr, layout));
  wire::PlaceReply reply;
  if (options_.nodes == 1 && options_.place_whole && source.store() != nullptr) {
    TR_ASSIGN_OR_RETURN(reply, options_.place_whole(source.store()));
  } else {
    TR_RETURN_IF_ERROR(StreamToRoot(source, *members[0].stub, reply));
  }
  TR_RETURN_IF_ERROR(TakeSummaries(reply, layout));
  // A placement by counts deals its primaries evenly; one by work keeps
  // the dealing its frames tuned, which the next frames correct.
  if (given == nullptr) layout.issue_shares.clear();
  if (plan)
    balance_.Placed(sample, *plan, source.scene().camera.position, held.version, layout.revision);
  members_.MarkPlaced(stubs, held.version);
  if (options_.log)
    LogF("treeray-coordinator", "placed %zu elements over %u slots (capacity %llu%s)\n",
         static_cast<size_t>(elements), options_.nodes,
         static_cast<unsigned long long>(layout.capacity),
         given != nullptr ? ", boundaries weighed by work" : "");
  return absl::OkStatus();
}

uint64_t PlacementDriver::BaseCapacity(uint64_t elements) const {
  return options_.capacity > 0 ? options_.capacity
                               : IntervalTree::DefaultCapacity(elements, options_.nodes);
}

absl::StatusOr<bool> PlacementDriver::BalanceWork(
    const FrameStats& stats, const std::vector<wire::NodeService::Stub*>& stubs,
    TreeLayout& layout) {
  const HeldScene::Snapshot held = scene_.Get();
  if (!held.source) return false;
  std::optional<WorkBalance::Proposal> p =
      balance_.AfterFrame(stats, held.version, layout.revision,
                          BaseCapacity(held.source->element_count()), options_.balance_min_gain);
  // The primaries' dealing follows the CPU too, whether or not the
  // placement moves.
  double moved = 0;
  if (stats.per_slot.size() == options_.nodes && options_.spread_primaries) {
    std::vector<double> shares = WorkBalance::IssueShares(stats, layout.issue_shares);
    for (size_t k = 0; k < shares.size(); ++k)
      moved = std::max(moved, std::abs(shares[k] - (layout.issue_shares.size() == shares.size()
                                                        ? layout.issue_shares[k]
                                                        : 1.0 / shares.size())));
    if (!shares.empty()) layout.issue_shares = std::move(shares);
  }
  // Small moves are noise: the dealing has settled.
  const bool dealt = moved > 0.05 / static_cast<double>(options_.nodes);
  if (!p) {
    if (dealt && options_.log)
      LogF("treeray-coordinator", "work balance: primaries dealt by CPU (a share moved %.4f)\n",
           moved);
    return dealt;
  }
  if (absl::Status fits = CheckShares(p->plan, members_.Members()); !fits.ok()) {
    // Memory comes first: the placement in force stays.
    if (options_.log)
      LogF("treeray-coordinator", "work balance: kept the placement: %s\n",
           std::string(fits.message()).c_str());
    return dealt;
  }
  const auto t0 = Clock::now();
  const absl::Status placed = PlaceWith(&p->plan, layout);
  activity_.Record("placement", placed, SecondsSince(t0));
  TR_RETURN_IF_ERROR(placed);
  if (options_.log)
    LogF("treeray-coordinator",
         "work balance: placed again (%.3f s): modelled speedup %.2f -> %.2f by the weights\n",
         SecondsSince(t0), p->speedup_now, p->speedup_new);
  EnsureCopies(stubs, layout);
  return true;
}

void PlacementDriver::EnsureCopies(const std::vector<wire::NodeService::Stub*>& stubs,
                                   TreeLayout& layout) {
  if (!options_.copies || options_.nodes < 2 || stubs.empty()) return;
  if (layout.copies_revision == layout.revision && layout.revision != 0) return;
  layout.copies_revision = 0;
  const auto t0 = Clock::now();
  // A small scene goes whole to every slot; else ancestors' sets only.
  std::vector<wire::CopyBatch> sets;
  bool whole = false;
  uint64_t elements = 0;
  for (uint64_t c : layout.counts) elements += c;
  // Read only what may fit: every record takes kMinRecordBytes or more.
  if (options_.whole_copy_bytes / kMinRecordBytes >= elements) {
    absl::StatusOr<std::vector<wire::CopyBatch>> read =
        ReadWholeScene(stubs, layout.revision, options_.whole_copy_bytes, cluster_key_);
    if (read.ok()) {
      sets = *std::move(read);
      whole = true;
    } else if (!absl::IsOutOfRange(read.status())) {
      LogF("treeray-coordinator", "copies: not sent, frames test no copies: %s\n",
           std::string(read.status().message()).c_str());
      return;
    }
  }
  absl::StatusOr<wire::CopyReply> reply =
      SendCopies(*stubs[0], layout.revision, whole, sets, cluster_key_);
  if (!reply.ok()) {
    LogF("treeray-coordinator", "copies: not sent, frames test no copies: %s\n",
         std::string(reply.status().message()).c_str());
    return;
  }
  layout.copies_revision = layout.revision;
  if (options_.log) {
    uint64_t bytes = 0, holders = 0;
    for (const wire::CopyHolder& h : reply->holders()) {
      bytes += h.bytes();
      holders += h.copies_of_size() > 0;
    }
    LogF("treeray-coordinator", "copies: %llu slots hold %llu bytes of %s (%.3f s)\n",
         static_cast<unsigned long long>(holders), static_cast<unsigned long long>(bytes),
         whole ? "the whole scene" : "ancestors' sets", SecondsSince(t0));
  }
}

absl::StatusOr<std::vector<uint64_t>> PlacementDriver::EnsureTextures(
    const std::vector<wire::NodeService::Stub*>& stubs, const TextureSet& textures,
    uint64_t scene_version) {
  if (textures.empty()) return std::vector<uint64_t>{};  // a scene without textures asks nothing
  auto sent =
      SendNeededTextures(stubs, textures, scene_version, cluster_key_, options_.rpc_deadline,
                         [this](Slot k, const std::string& step, const grpc::Status& st) {
                           return members_.NodeError(k, step, st);
                         });
  if (!sent.ok()) return sent.status();
  if (sent->textures > 0 && options_.log)
    LogF("treeray-coordinator", "textures: %u sent, %llu bytes\n", sent->textures,
         static_cast<unsigned long long>(sent->bytes));
  return sent->held_bytes;
}

}  // namespace treeray
