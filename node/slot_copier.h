// One slot's part in sending copies down the tree (TakeCopies). Ancestors'
// copies: it keeps what its parent sent as its copies, and sends that on to
// each child with its own set, when its own set is small enough to copy
// (kCopySetBytes). A whole scene's copies (the stream's `whole_scene`):
// it keeps every set that came, its own too, and sends them on as they
// are. The copies a slot keeps are bounded by its memory
// (CopiesBudgetBytes); a slot over it keeps none, and its children get
// only its own set (a whole scene: all of it still). Levels work in turn,
// each after its parent's stream ends.
#pragma once

#include <cstdint>
#include <functional>

#include "absl/status/status.h"
#include "node/slot_host.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

// A set is copied down when its store takes at most this many bytes.
inline constexpr uint64_t kCopySetBytes = uint64_t{16} << 20;
// What a slot's copies may take: an eighth of its --memory, at most 64 MiB,
// and at most a quarter of what its memory leaves over `used_bytes` (its
// share and what else it holds now), so that frames keep their room.
uint64_t CopiesBudgetBytes(uint64_t memory_bytes, uint64_t used_bytes);

class SlotCopier {
 public:
  // `cluster_key`: what the streams to the children carry.
  SlotCopier(SlotHost& slot, std::function<uint64_t()> cluster_key)
      : slot_(slot), cluster_key_(std::move(cluster_key)) {}

  // The batches come from `next` (false at the stream's end). Errors name
  // the slot; the reply lists this slot and every slot below it.
  absl::Status Take(const std::function<bool(wire::CopyBatch*)>& next, wire::CopyReply& reply);

  // This slot's own set, in batches of `revision`, into `write` (false:
  // the reader went away). Errors name the slot.
  absl::Status ReadSet(uint64_t revision, const std::function<bool(wire::CopyBatch)>& write);

 private:
  SlotHost& slot_;
  const std::function<uint64_t()> cluster_key_;
};

}  // namespace treeray
