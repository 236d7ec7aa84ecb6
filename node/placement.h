// One slot's part in placing a scene (the per-slot balancing step of
// common/interval_tree.h): the elements that reach this slot are checked
// and gathered, the slot keeps its share and says which go to each child,
// and builds its intersector from what it keeps. No gRPC here: the node's
// service (node/node_host.h) streams the batches in and the children's
// shares out.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/element_store.h"
#include "common/embree_device.h"
#include "common/interval_tree.h"
#include "node/processor.h"
#include "node/scene_wire.h"
#include "proto/cluster.pb.h"

namespace treeray {

class SlotPlacement {
 public:
  struct Limits {
    Slot slot = 0;
    Slot slot_count = 0;
    uint64_t capacity = 0;
    uint32_t element_count = 0;  // ids are below it
    size_t materials = 0;
  };
  explicit SlotPlacement(Limits limits);

  // Checks and takes one batch; errors name the element.
  absl::Status Add(const wire::ElementBatch& batch);
  // After the last batch: refuses an id given twice, then balances.
  absl::Status Balance();
  // The children's shares (after Balance): whether `side` has one, and its
  // elements as wire batches of at most `per_batch`.
  bool HasChild(int side) const { return state_->HasChild(side); }
  template <typename F>
  bool ForEachChildBatch(int side, int per_batch, F write) const {
    ElementBatchWriter out;
    for (const ElementId id : to_child_[side]) {
      ToWireElement(id, out);
      if (out.count() >= static_cast<uint32_t>(per_batch) && !write(out.Take())) return false;
    }
    return out.count() == 0 || write(out.Take());
  }
  // This slot's intersector over the elements it keeps. A slot with no
  // children (every slot of N = 1, and the leaves) lets go of what it was
  // given first, so that it is not held while Embree builds.
  absl::StatusOr<std::shared_ptr<const Processor>> Build(const std::shared_ptr<EmbreeDevice>& device,
                                                         const ShadingContext& shading, double ray_reach);
  // This slot's line of the placement reply.
  void Summarize(wire::SlotSummary& out) const;
  // A tree of one slot keeps every element (the rules' childless node):
  // its intersector is built over `elements` as they are, shared with
  // whoever holds them (the embedded default's scene), with no copy, no
  // wire and no balancing; `out` gets the slot's summary. Checks every
  // element's material against `materials`.
  static absl::StatusOr<std::shared_ptr<const Processor>> KeepWhole(
      std::shared_ptr<const ElementStore> elements, size_t materials, const std::shared_ptr<EmbreeDevice>& device,
      const ShadingContext& shading, double ray_reach, wire::SlotSummary& out);
  std::unique_ptr<SlotState> TakeState() { return std::move(state_); }

 private:
  // The entry of `given_` holding element `id`.
  uint32_t Find(ElementId id) const;
  void ToWireElement(ElementId id, ElementBatchWriter& out) const;

  const Limits limits_;
  // What reached this slot, compactly, vertices shared as in their mesh.
  std::unique_ptr<ElementStore> given_ = std::make_unique<ElementStore>();
  std::unique_ptr<VertexSharingBuilder> builder_ = std::make_unique<VertexSharingBuilder>(*given_);
  std::vector<uint32_t> by_id_;  // entries of given_ in id order, once balanced
  std::vector<TreeElement> boxes_;
  std::unique_ptr<SlotState> state_;
  // Each child's share by id (its elements are in given_; boxes are
  // made again where they arrive).
  std::vector<ElementId> to_child_[2];
};

}  // namespace treeray
