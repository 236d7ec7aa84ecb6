// One slot's part in editing the placed tree (the paper's live tree) over
// the wire: an edit batch from the parent applied here by the interval
// rules (node/slot_edit.h), what leaves or moves below passed on to the
// children, balancing as placement does, and the rules repaired by pulling
// a child subtree's extreme element up (Extreme). One edit at a time per
// slot; a slot asks only its children, so edits cannot wait in a cycle.
#pragma once

#include "absl/status/status.h"
#include "node/slot_host.h"
#include "proto/cluster.grpc.pb.h"

namespace treeray {

class SlotEditor {
 public:
  explicit SlotEditor(SlotHost& slot) : slot_(slot) {}

  // Applies `batch` to this slot's subtree; `reply` gathers the summaries
  // of the slots that changed, the transfers and the removals not found.
  absl::Status Edit(const wire::EditBatch& batch, wire::EditReply& reply);
  // The subtree's least lo (or greatest hi) on an axis, taken out of it
  // when asked (a repair above).
  absl::Status Extreme(const wire::ExtremeRequest& request, wire::ExtremeReply& reply);

 private:
  SlotHost& slot_;
};

}  // namespace treeray
