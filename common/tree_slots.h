// Slot arithmetic of the tree of processors (DESIGN.md): heap numbering,
// depth, dividing axis and path codes, as pure functions.
#pragma once

#include <bit>
#include <cstdint>
#include <string>

namespace treeray {

using Slot = uint32_t;
inline constexpr Slot kRootSlot = 1;

inline Slot ParentSlot(Slot k) { return k / 2; }
inline Slot LeftSlot(Slot k) { return 2 * k; }
inline Slot RightSlot(Slot k) { return 2 * k + 1; }
inline bool IsLeftChild(Slot k) { return k % 2 == 0; }
// floor(log2 k); the root has depth 0.
inline int SlotDepth(Slot k) { return std::bit_width(k) - 1; }
// x, y, z, x, ... by depth.
inline int DividingAxis(Slot k) { return SlotDepth(k) % 3; }
// True when `a` is `k` or one of its ancestors.
inline bool IsAncestorOrSelf(Slot a, Slot k) {
  const int d = SlotDepth(k) - SlotDepth(a);
  return d >= 0 && (k >> d) == a;
}

// The paper's code: "C" for the root, then L/R per level from the root,
// ending in C: slot 2 is "LC", slot 5 is "LRC".
std::string PathCode(Slot k);

// How many of the slots 1..n lie in the subtree rooted at k.
uint64_t SubtreeSlotCount(Slot k, uint64_t n);

}  // namespace treeray
