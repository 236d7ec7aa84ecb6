#include "node/slot_copier.h"

#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"
#include "cluster/scene_wire.h"
#include "cluster/transport.h"
#include "common/log_line.h"
#include "common/status_macros.h"
#include "node/copies_cache.h"
#include "node/slot_copies.h"

namespace treeray {

uint64_t CopiesBudgetBytes(uint64_t memory_bytes, uint64_t used_bytes) {
  const uint64_t left = memory_bytes > used_bytes ? memory_bytes - used_bytes : 0;
  return std::min({memory_bytes / 8, uint64_t{64} << 20, left / 4});
}

namespace {

// `store`'s records as batches of slot `of`, into `write` until it fails;
// an empty store as one empty batch.
bool WriteSet(const ElementStore& store, Slot of, uint64_t revision,
              const std::function<bool(wire::CopyBatch)>& write) {
  ElementBatchWriter w;
  auto flush = [&] {
    wire::CopyBatch b;
    b.set_revision(revision);
    b.set_of_slot(of);
    *b.mutable_elements() = w.Take();
    return write(std::move(b));
  };
  for (size_t i = 0; i < store.size(); ++i) {
    w.Add(store.id(i), store.Get(i));
    if (w.count() == kElementsPerBatch && !flush()) return false;
  }
  return (w.count() == 0 && !store.empty()) || flush();
}

}  // namespace

absl::Status SlotCopier::ReadSet(uint64_t revision,
                                 const std::function<bool(wire::CopyBatch)>& write) {
  TR_ASSIGN_OR_RETURN(const SlotHost::Share share, slot_.HeldShare());
  if (!WriteSet(share.geometry->elements(), share.config->slot, revision, write))
    return absl::CancelledError(
        absl::StrCat("slot ", share.config->slot, ": read set: the reader went away"));
  return absl::OkStatus();
}

absl::Status SlotCopier::Take(const std::function<bool(wire::CopyBatch*)>& next,
                              wire::CopyReply& reply) {
  TR_ASSIGN_OR_RETURN(const SlotHost::Share share, slot_.HeldShare());
  const SlotHost::Config& cfg = *share.config;
  const std::string where = absl::StrCat("slot ", cfg.slot, ": copies: ");
  const uint64_t budget = CopiesBudgetBytes(slot_.memory_bytes(), slot_.UsedBytes());
  uint64_t revision = 0, bytes = 0;
  bool over_budget = false, whole = false;
  auto store = std::make_shared<ElementStore>();
  std::map<Slot, SlotCopies::Source> sources;
  std::vector<wire::CopyBatch> onward;  // what came, sent on as it came
  wire::CopyBatch msg;
  bool first = true;
  while (next(&msg)) {
    if (first) {
      revision = msg.revision();
      whole = msg.whole_scene();
      if (revision == 0) return absl::InvalidArgumentError(where + "revision 0");
      first = false;
    } else if (msg.revision() != revision) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "revision ", msg.revision(), " after ", revision, " in one stream"));
    }
    // A whole scene's slot with no elements sends one empty batch: its set
    // is held (empty), so rays need not visit it.
    if (msg.elements().count() == 0 && (!whole || msg.of_slot() == 0)) continue;
    const Slot of = msg.of_slot();
    if (whole ? (of < 1 || of > cfg.slot_count)
              : (of == cfg.slot || !IsAncestorOrSelf(of, cfg.slot)))
      return absl::InvalidArgumentError(
          absl::StrCat(where, "a set of slot ", of,
                       whole ? ", which is not in the tree" : ", which is not an ancestor"));
    bytes += 2 * msg.ByteSizeLong();  // the store and its BVH take about twice the records
    if (bytes > budget && !over_budget) {
      // Kept by none here; what is held so far goes too (a partial set
      // would miss hits), and of ancestors' sets nothing from above is
      // passed on. A whole scene goes on: the children may have the room.
      over_budget = true;
      if (!whole) onward.clear();
      store = std::make_shared<ElementStore>();
      sources.clear();
    }
    if (over_budget) {
      if (whole) onward.push_back(std::move(msg));
      continue;
    }
    SlotCopies::Source& src = sources[of];
    src.slot = of;
    TR_RETURN_IF_ERROR(
        DecodeElements(msg.elements(), cfg.element_count, cfg.materials.size(),
                       [&](ElementId id, const Element& e, absl::string_view record) {
                         store->Add(id, e);
                         ++src.elements;
                         src.fingerprint += RecordFingerprint(id, record);
                         return absl::OkStatus();
                       }));
    onward.push_back(std::move(msg));
  }
  if (first) return absl::InvalidArgumentError(where + "an empty stream (no revision)");
  if (over_budget)
    LogF("treeray-node", "slot %u: copies: %llu bytes from above exceed its %llu; none kept\n",
         cfg.slot, static_cast<unsigned long long>(bytes), static_cast<unsigned long long>(budget));

  const ElementStore& own = share.geometry->elements();
  const bool has_children = LeftSlot(cfg.slot) <= cfg.slot_count;
  struct Child {
    Slot slot = 0;
    grpc::ClientContext ctx;
    wire::CopyReply reply;
    std::unique_ptr<grpc::ClientWriter<wire::CopyBatch>> writer;
  };
  Child children[2];
  for (int side = 0; side < 2 && has_children; ++side) {
    Child& c = children[side];
    c.slot = side == 0 ? LeftSlot(cfg.slot) : RightSlot(cfg.slot);
    if (c.slot > cfg.slot_count) continue;
    wire::NodeService::Stub* stub = slot_.Peer(c.slot);
    if (stub == nullptr)
      return absl::FailedPreconditionError(absl::StrCat(where, "no channel to slot ", c.slot));
    AddClusterKey(c.ctx, cluster_key_());
    c.writer = stub->TakeCopies(&c.ctx, &c.reply);
  }
  // What came goes to both children as it is, then this slot's own set,
  // when it is small (a whole scene has it already), a batch at a time:
  // no second copy of the set is held here.
  bool writing[2] = {children[0].writer != nullptr, children[1].writer != nullptr};
  auto to_children = [&](const wire::CopyBatch& b) {
    for (int side = 0; side < 2; ++side)
      if (writing[side]) writing[side] = children[side].writer->Write(b);
    return writing[0] || writing[1];
  };
  if (writing[0] || writing[1]) {
    wire::CopyBatch head;  // the revision, even when nothing else goes
    head.set_revision(revision);
    head.set_whole_scene(whole);
    bool ok = to_children(head);
    for (size_t i = 0; i < onward.size() && ok; ++i) ok = to_children(onward[i]);
    if (ok && !whole && !own.empty() && own.HeapBytes() <= kCopySetBytes)
      WriteSet(own, cfg.slot, revision, to_children);
    for (Child& c : children)
      if (c.writer != nullptr) (void)c.writer->WritesDone();  // Finish below says how it went
  }
  onward.clear();
  onward.shrink_to_fit();

  // The copies' geometry is built while the children build theirs, or
  // shared with another slot of this process that holds the same sets.
  std::shared_ptr<const SlotCopies> copies;
  if (!store->empty()) {
    store->ShrinkToFit();
    std::vector<SlotCopies::Source> held;
    for (const auto& [slot, src] : sources) held.push_back(src);
    TR_ASSIGN_OR_RETURN(std::shared_ptr<EmbreeDevice> device, slot_.Device());
    // The copies' shading context is the frame's (RayProtocol's), never
    // the geometry's: it is left empty, since a shared one may outlive
    // the configuration of the slot that built it.
    auto geometry = CopiesCache::GetOrBuild(
        revision, held, [&]() -> absl::StatusOr<std::shared_ptr<const SlotGeometry>> {
          auto g = SlotGeometry::Create(device, store, ShadingContext{}, cfg.ray_reach);
          if (!g.ok()) return g.status();
          return std::shared_ptr<const SlotGeometry>(*std::move(g));
        });
    if (!geometry.ok())
      return absl::Status(geometry.status().code(),
                          where + std::string(geometry.status().message()));
    copies = std::make_shared<SlotCopies>(revision, cfg.slot_count, std::move(held),
                                          *std::move(geometry));
  }
  absl::Status children_status;
  for (Child& c : children) {
    if (c.writer == nullptr) continue;
    const grpc::Status st = c.writer->Finish();
    if (!st.ok() && children_status.ok())
      children_status = absl::Status(
          ToAbsl(st).code(), absl::StrCat(where, "slot ", c.slot, ": ", st.error_message()));
    if (st.ok())
      for (const wire::CopyHolder& h : c.reply.holders()) *reply.add_holders() = h;
  }
  TR_RETURN_IF_ERROR(children_status);
  wire::CopyHolder& me = *reply.add_holders();
  me.set_slot(cfg.slot);
  if (copies) {
    for (const SlotCopies::Source& s : copies->sources()) me.add_copies_of(s.slot);
    me.set_bytes(store->HeapBytes());
  }
  return slot_.SetCopies(share.config, std::move(copies), where);
}

}  // namespace treeray
