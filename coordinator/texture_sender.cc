#include "coordinator/texture_sender.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "cluster/transport.h"
#include "coordinator/node_calls.h"

namespace treeray {
namespace {

wire::TextureWrap ToWire(TextureWrap w) { return static_cast<wire::TextureWrap>(w); }

// Slot `k`'s missing textures, streamed in pieces.
grpc::Status PutTextures(wire::NodeService::Stub& stub, const TextureSet& textures,
                         const std::vector<uint32_t>& ids, uint64_t scene_version,
                         uint64_t cluster_key, absl::Duration deadline, uint64_t* bytes,
                         wire::TextureNeeds* reply) {
  std::unique_ptr<grpc::ClientContext> ctx = CallContext(deadline);
  AddClusterKey(*ctx, cluster_key);
  auto writer = stub.PutTextures(ctx.get(), reply);
  bool ok = true;
  for (size_t i = 0; i < ids.size() && ok; ++i) {
    const Texture& t = *textures[ids[i]];
    size_t offset = 0;
    do {
      wire::TextureChunk c;
      c.set_scene_version(scene_version);
      c.set_id(ids[i]);
      c.set_offset(offset);
      if (offset == 0) {
        c.set_width(t.width);
        c.set_height(t.height);
        c.set_wrap_u(ToWire(t.wrap_u));
        c.set_wrap_v(ToWire(t.wrap_v));
      }
      const size_t n = std::min(kTexturePieceBytes, t.texels.size() - offset);
      c.set_texels(reinterpret_cast<const char*>(t.texels.data()) + offset, n);
      offset += n;
      ok = writer->Write(c);
    } while (ok && offset < t.texels.size());
    *bytes += t.texels.size();
  }
  (void)writer->WritesDone();  // Finish says how it went
  return writer->Finish();
}

}  // namespace

absl::StatusOr<TexturesSent> SendNeededTextures(const std::vector<wire::NodeService::Stub*>& stubs,
                                                const TextureSet& textures, uint64_t scene_version,
                                                uint64_t cluster_key, absl::Duration deadline,
                                                const NodeErrorFn& node_error) {
  std::vector<Slot> slots;
  for (Slot k = 1; k <= stubs.size(); ++k) slots.push_back(k);
  std::vector<std::unique_ptr<grpc::ClientContext>> ctxs = CallContexts(slots.size(), deadline);
  for (auto& c : ctxs) AddClusterKey(*c, cluster_key);
  wire::TextureQuery q;
  q.set_scene_version(scene_version);
  std::vector<wire::TextureNeeds> needs;
  const std::vector<grpc::Status> st =
      CallEach(slots, std::move(ctxs), needs,
               [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
                 return stubs[k - 1]->AsyncNeedTextures(ctx, q, cq);
               });
  TexturesSent sent;
  for (size_t i = 0; i < slots.size(); ++i) {
    if (!st[i].ok()) return node_error(slots[i], "need textures", st[i]);
    std::vector<uint32_t> ids;
    for (int j = 0; j < needs[i].missing_size(); ++j) ids.push_back(needs[i].missing(j));
    for (uint32_t id : ids)
      if (id >= textures.size() || !textures[id])
        return absl::InternalError(absl::StrCat("slot ", slots[i], " needs texture ", id,
                                                ", which the scene (", textures.size(),
                                                " textures) lacks"));
    sent.held_bytes.push_back(needs[i].held_bytes());
    if (ids.empty()) continue;
    wire::TextureNeeds after;
    // Texels take longer than a control call: a minute at least.
    const grpc::Status put =
        PutTextures(*stubs[slots[i] - 1], textures, ids, scene_version, cluster_key,
                    std::max(deadline, absl::Seconds(60)), &sent.bytes, &after);
    if (!put.ok()) return node_error(slots[i], "put textures", put);
    sent.held_bytes.back() = after.held_bytes();
    sent.textures += static_cast<uint32_t>(ids.size());
  }
  return sent;
}

}  // namespace treeray
