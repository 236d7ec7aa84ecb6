#include "common/tree_slots.h"

namespace treeray {

std::string PathCode(Slot k) {
  std::string code;
  for (int d = SlotDepth(k) - 1; d >= 0; --d) code += ((k >> d) & 1) ? 'R' : 'L';
  code += 'C';
  return code;
}

uint64_t SubtreeSlotCount(Slot k, uint64_t n) {
  uint64_t count = 0;
  for (uint64_t first = k, width = 1; first <= n; first *= 2, width *= 2) {
    const uint64_t last = first + width - 1;
    count += (last <= n ? last : n) - first + 1;
  }
  return count;
}

}  // namespace treeray
