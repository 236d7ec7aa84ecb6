// Sends a textured scene's textures before a frame: each slot says which
// textures its elements (of its share and its copies) use and it lacks
// (NeedTextures), and is sent those alone (PutTextures), in pieces. A slot
// whose elements use no texture is sent none, and a slot that holds what
// it needs is sent nothing.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "common/texture.h"
#include "common/tree_slots.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

// The texel bytes of one PutTextures message: well under gRPC's 4 MiB.
inline constexpr size_t kTexturePieceBytes = size_t{1} << 20;

struct TexturesSent {
  uint32_t textures = 0;             // sent, over all slots
  uint64_t bytes = 0;                // of texels sent
  std::vector<uint64_t> held_bytes;  // what each slot holds after (index = slot - 1)
};

// What a slot's failed call means to the caller (Membership::NodeError).
using NodeErrorFn = std::function<absl::Status(Slot, const std::string&, const grpc::Status&)>;

// stubs[k - 1] is slot k's node; `textures` the scene's, by id.
absl::StatusOr<TexturesSent> SendNeededTextures(const std::vector<wire::NodeService::Stub*>& stubs,
                                                const TextureSet& textures, uint64_t scene_version,
                                                uint64_t cluster_key, absl::Duration deadline,
                                                const NodeErrorFn& node_error);

}  // namespace treeray
