// One slot's part of a placement over the wire: a stream opened to each
// child before the first element arrives, every batch that reaches the
// slot sorted by its split as it is read (node/placement.h) and the
// children's records written on at once, so that every level of the tree
// places at the same time; then the slot builds its geometry while its
// children build theirs, and the subtree's summaries go back up.
#pragma once

#include <functional>
#include <memory>

#include "absl/status/statusor.h"
#include "node/slot_host.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class SlotPlacer {
 public:
  // `cluster_key`: what the placement the slot passes on carries.
  SlotPlacer(SlotHost& slot, std::function<uint64_t()> cluster_key)
      : slot_(slot), cluster_key_(std::move(cluster_key)) {}

  // The batches come from `next` (false at the stream's end); `cancelled`
  // says whether the sender gave up. Errors name the slot.
  absl::Status Place(const std::function<bool(wire::ElementBatch*)>& next,
                     const std::function<bool()>& cancelled, wire::PlaceReply& reply);
  // Place for a tree of one slot in this process (the embedded default at
  // N = 1): the slot keeps `elements` as they are, shared, not streamed.
  absl::StatusOr<wire::PlaceReply> PlaceWhole(std::shared_ptr<const ElementStore> elements);

 private:
  SlotHost& slot_;
  const std::function<uint64_t()> cluster_key_;
};

}  // namespace treeray
