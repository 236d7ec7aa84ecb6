// One slot's part in placing a scene as it streams through the tree
// (common/placement_plan.h): each element that reaches the slot is checked
// and either kept (into the slot's store and interval state) or handed on,
// record for record, to the child its split names, the moment it is read.
// The slot holds its share and the batches in flight, never a subtree's
// elements. No gRPC here: the node's placer (node/slot_placer.h) carries
// the batches in and out.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "cluster/scene_wire.h"
#include "common/element_store.h"
#include "common/embree_device.h"
#include "common/interval_tree.h"
#include "common/placement_plan.h"
#include "node/slot_geometry.h"
#include "proto/cluster.pb.h"

namespace treeray {

class SlotPlacement {
 public:
  struct Limits {
    Slot slot = 0;
    Slot slot_count = 0;
    uint64_t capacity = 0;       // elements the slot holds before it balances
    uint32_t element_count = 0;  // ids are below it
    size_t materials = 0;
    SlotSplit split;          // keeps all at a slot with no children
    uint64_t keep_bytes = 0;  // what the slot's share may take; 0 = no limit
  };
  // A full batch for child `side` (kLeftSide, kRightSide); false when the
  // child stopped taking them.
  using SendFn = std::function<bool(int side, wire::ElementBatch&& batch)>;

  SlotPlacement(Limits limits, SendFn send);

  // Checks one batch and sorts its elements; errors name the element. A
  // share that outgrows keep_bytes fails (RESOURCE_EXHAUSTED) as soon as
  // it does, saying what it needs and has. UNAVAILABLE when a child
  // stopped taking elements (its own status says why).
  absl::Status Add(const wire::ElementBatch& batch);
  // After the last batch: the slot's interval state takes its share and
  // the children's summaries, the paper's balancing settles a share the
  // split left above capacity (its moves go on to the children like the
  // rest), and the children's partial batches go out.
  absl::Status Finish();
  uint64_t received() const { return received_; }
  uint64_t sent(int side) const { return sent_[side]; }

  // This slot's intersector over the elements it keeps; the store is let
  // go of as Embree takes it.
  absl::StatusOr<std::shared_ptr<const SlotGeometry>> Build(
      const std::shared_ptr<EmbreeDevice>& device, const ShadingContext& shading, double ray_reach);
  // This slot's line of the placement reply.
  void Summarize(wire::SlotSummary& out) const;
  // A tree of one slot keeps every element (the rules' childless node):
  // its intersector is built over `elements` as they are, shared with
  // whoever holds them (the embedded default's scene), with no copy, no
  // wire and no balancing; `out` gets the slot's summary. Checks every
  // element's material against `materials`.
  static absl::StatusOr<std::shared_ptr<const SlotGeometry>> KeepWhole(
      std::shared_ptr<const ElementStore> elements, size_t materials,
      const std::shared_ptr<EmbreeDevice>& device, const ShadingContext& shading, double ray_reach,
      wire::SlotSummary& out);
  std::unique_ptr<SlotState> TakeState() { return std::move(state_); }

 private:
  absl::Status CheckKeeps() const;
  // Whether the share is above capacity at a slot with children: only then
  // does the interval state hold elements one by one (to choose moves).
  bool Balances() const;
  // The store entries the settling may read, in entry order.
  std::vector<uint32_t> MoveCandidates() const;
  // `held`: the entries the state holds one by one.
  absl::Status Settle(const std::vector<uint32_t>& held);
  static absl::Status ChildStopped(int side);  // UNAVAILABLE naming the side
  bool Send(int side);

  const Limits limits_;
  const SendFn send_;
  const int axis_;
  uint64_t received_ = 0;
  std::vector<bool> seen_;  // by id: none twice
  std::unique_ptr<ElementStore> kept_ = std::make_unique<ElementStore>();
  std::unique_ptr<VertexSharingBuilder> builder_ = std::make_unique<VertexSharingBuilder>(*kept_);
  ElementBatchWriter out_[2];
  uint64_t sent_[2] = {0, 0};
  Box sent_box_[2];
  std::unique_ptr<SlotState> state_;
};

}  // namespace treeray
