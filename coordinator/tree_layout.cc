#include "coordinator/tree_layout.h"

#include "absl/strings/str_cat.h"
#include "cluster/scene_wire.h"

namespace treeray {

void TreeLayout::Reset(Slot n) {
  c_boxes.assign(n + 1, Box());
  subtree_boxes.assign(n + 1, Box());
  counts.assign(n + 1, 0);
}

absl::Status TreeLayout::Update(const wire::SlotSummary& s, Slot n) {
  if (s.slot() < 1 || s.slot() > n || s.slot() >= counts.size())
    return absl::InternalError(absl::StrCat("bad summary for slot ", s.slot()));
  auto c = FromWire(s.c_box(), "c_box");
  if (!c.ok()) return c.status();
  auto sub = FromWire(s.subtree_box(), "subtree_box");
  if (!sub.ok()) return sub.status();
  c_boxes[s.slot()] = *c;
  subtree_boxes[s.slot()] = *sub;
  counts[s.slot()] = s.elements();
  return absl::OkStatus();
}

Slot TreeLayout::CameraSlot(const Vec3& eye, Slot n) const {
  // The camera's node: the deepest slot whose subtree box holds the eye
  // (the local origin), among subtrees that hold anything.
  std::vector<uint64_t> subtree(n + 2, 0);
  for (Slot k = n; k >= 1; --k)
    subtree[k] =
        counts[k] + (2 * k <= n ? subtree[2 * k] : 0) + (2 * k + 1 <= n ? subtree[2 * k + 1] : 0);
  Slot camera_slot = kRootSlot;
  for (;;) {
    Slot next = 0;
    for (Slot c : {LeftSlot(camera_slot), RightSlot(camera_slot)})
      if (c <= n && subtree[c] > 0 && subtree_boxes[c].Contains(eye)) next = c;
    if (next == 0) break;
    camera_slot = next;
  }
  return camera_slot;
}

}  // namespace treeray
