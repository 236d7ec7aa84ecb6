#include "coordinator/copies_sender.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"
#include "cluster/transport.h"

namespace treeray {
namespace {

void SetDeadline(grpc::ClientContext& ctx, uint64_t cluster_key) {
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  AddClusterKey(ctx, cluster_key);
}

}  // namespace

absl::StatusOr<std::vector<wire::CopyBatch>> ReadWholeScene(
    const std::vector<wire::NodeService::Stub*>& stubs, uint64_t revision, uint64_t max_bytes,
    uint64_t cluster_key) {
  std::vector<wire::CopyBatch> sets;
  uint64_t bytes = 0;
  for (size_t i = 0; i < stubs.size(); ++i) {
    const std::string where = absl::StrCat("whole scene's copies: slot ", i + 1, ": ");
    if (stubs[i] == nullptr) return absl::FailedPreconditionError(where + "no node");
    grpc::ClientContext ctx;
    SetDeadline(ctx, cluster_key);
    wire::SetRequest request;
    request.set_revision(revision);
    auto reader = stubs[i]->ReadSet(&ctx, request);
    wire::CopyBatch b;
    while (reader->Read(&b)) {
      if (b.revision() != revision || b.of_slot() != i + 1) {
        ctx.TryCancel();
        (void)reader->Finish();
        return absl::InternalError(
            absl::StrCat(where, "a batch of slot ", b.of_slot(), " at revision ", b.revision()));
      }
      bytes += b.ByteSizeLong();
      if (bytes > max_bytes) {
        ctx.TryCancel();
        (void)reader->Finish();
        return absl::OutOfRangeError(
            absl::StrCat("whole scene's copies: more than ", max_bytes, " bytes of sets"));
      }
      sets.push_back(std::move(b));
    }
    if (const grpc::Status st = reader->Finish(); !st.ok())
      return absl::Status(ToAbsl(st).code(), where + st.error_message());
  }
  return sets;
}

absl::StatusOr<wire::CopyReply> SendCopies(wire::NodeService::Stub& root, uint64_t revision,
                                           bool whole_scene,
                                           const std::vector<wire::CopyBatch>& sets,
                                           uint64_t cluster_key) {
  grpc::ClientContext ctx;
  SetDeadline(ctx, cluster_key);
  wire::CopyReply reply;
  auto writer = root.TakeCopies(&ctx, &reply);
  wire::CopyBatch head;
  head.set_revision(revision);
  head.set_whole_scene(whole_scene);
  bool ok = writer->Write(head);
  for (size_t i = 0; i < sets.size() && ok; ++i) ok = writer->Write(sets[i]);
  (void)writer->WritesDone();  // Finish says how it went
  if (const grpc::Status st = writer->Finish(); !st.ok()) return ToAbsl(st);
  return reply;
}

}  // namespace treeray
