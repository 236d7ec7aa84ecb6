// Sends the copies of one layout revision down the tree before a frame
// (node/slot_copier.h keeps them at each slot). A scene whose slots' sets
// together are small goes whole to every slot: its sets are read from
// their slots (ReadSet; placement stays the authority) and sent into the
// root with `whole_scene`, so a ray meets no slot but the one that issued
// it. A larger scene sends ancestors' sets only: the root's stream opens
// with the revision alone, and each slot adds its own set when small.
#pragma once

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

// A whole scene is copied when its sets take at most this many bytes on
// the wire (each slot then keeps about twice that: the store and its BVH).
inline constexpr uint64_t kWholeSceneCopyBytes = uint64_t{10} << 20;

// Every slot's set (stubs[k - 1] is slot k's node) as batches of
// `revision`, or OUT_OF_RANGE as soon as they pass `max_bytes`. Errors
// name the slot.
absl::StatusOr<std::vector<wire::CopyBatch>> ReadWholeScene(
    const std::vector<wire::NodeService::Stub*>& stubs, uint64_t revision, uint64_t max_bytes,
    uint64_t cluster_key);

// Opens the root's TakeCopies stream with `revision` (and `whole_scene`
// when `sets` is the whole scene's), sends `sets` and returns what each
// slot holds.
absl::StatusOr<wire::CopyReply> SendCopies(wire::NodeService::Stub& root, uint64_t revision,
                                           bool whole_scene,
                                           const std::vector<wire::CopyBatch>& sets,
                                           uint64_t cluster_key);

}  // namespace treeray
