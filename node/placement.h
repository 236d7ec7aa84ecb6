// One slot's part in placing a scene (the per-slot balancing step of
// common/interval_tree.h): the elements that reach this slot are checked
// and gathered, the slot keeps its share and says which go to each child,
// and builds its intersector from what it keeps. No gRPC here: the node's
// placer (node/slot_placer.h) streams the batches in and the children's
// shares out.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "cluster/scene_wire.h"
#include "cluster/share_bytes.h"
#include "common/element_store.h"
#include "common/embree_device.h"
#include "common/interval_tree.h"
#include "node/slot_geometry.h"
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
    uint64_t memory_bytes = 0;  // what the slot may hold; 0 = no limit
  };
  explicit SlotPlacement(Limits limits);

  // Checks and takes one batch; errors name the element. A slot given
  // more than its memory holds fails (RESOURCE_EXHAUSTED) saying how much
  // is missing, as soon as it is, before it is all held.
  absl::Status Add(wire::ElementBatch&& batch);
  // After the last batch (an id given twice was refused as it came); fails
  // when the share the slot keeps needs more than its memory.
  absl::Status Balance();
  // The children's shares (after Balance): whether `side` has one, and its
  // elements as wire batches of at most `per_batch`.
  bool HasChild(int side) const { return state_->HasChild(side); }
  template <typename F>
  bool ForEachChildBatch(int side, int per_batch, F write) const {
    ElementBatchWriter out;
    for (const uint32_t entry : to_child_[side]) {
      out.AddRecord(Record(entry));
      if (out.count() >= static_cast<uint32_t>(per_batch) && !write(out.Take())) return false;
    }
    return out.count() == 0 || write(out.Take());
  }
  // This slot's intersector over the elements it keeps. A slot with no
  // children (every slot of N = 1, and the leaves) lets go of what it was
  // given first, so that it is not held while Embree builds.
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
  // Entry `entry`'s record as it arrived.
  absl::string_view Record(uint32_t entry) const;
  // RESOURCE_EXHAUSTED when `count` elements at `per_element` bytes do
  // not fit; `what` says which they are.
  absl::Status CheckFits(uint64_t count, uint64_t per_element, const char* what) const;

  const Limits limits_;
  // A slot with children in the tree passes most of what it is given on:
  // it holds the records as they came (passed on byte for byte, with no
  // vertex lookups) and makes a store only of what it keeps. A slot with
  // none keeps all: it builds its store as the records arrive, vertices
  // shared as in their mesh.
  const bool may_pass_on_;
  std::vector<std::string> batches_;  // the records as received
  std::vector<uint64_t> records_;     // per entry: batch << 32 | offset
  std::unique_ptr<ElementStore> given_ = std::make_unique<ElementStore>();
  std::unique_ptr<VertexSharingBuilder> builder_ = std::make_unique<VertexSharingBuilder>(*given_);
  std::vector<bool> seen_;          // by id, while elements arrive: none twice
  std::vector<TreeElement> boxes_;  // one per entry, in arrival order
  std::unique_ptr<SlotState> state_;
  // Each child's share as entries (boxes are made again where they
  // arrive).
  std::vector<uint32_t> to_child_[2];
};

}  // namespace treeray
