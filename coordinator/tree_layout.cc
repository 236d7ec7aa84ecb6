#include "coordinator/tree_layout.h"

#include <atomic>
#include <random>

#include "absl/strings/str_cat.h"
#include "cluster/scene_wire.h"

namespace treeray {
namespace {

uint64_t FreshRevision() {
  static std::atomic<uint64_t> next{std::random_device{}() | 1};
  // Odd steps of a 64-bit counter, mixed: never 0, never repeated.
  uint64_t z = next.fetch_add(0x9E3779B97F4A7C16ull) + 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  z ^= z >> 31;
  return z != 0 ? z : 1;
}

}  // namespace

void TreeLayout::Reset(Slot n) {
  revision = FreshRevision();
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
  revision = FreshRevision();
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
