#include "common/tree_slots.h"

#include <gtest/gtest.h>

namespace treeray {
namespace {

TEST(TreeSlots, HeapNumbering) {
  for (Slot k = 1; k < 5000; ++k) {
    EXPECT_EQ(ParentSlot(LeftSlot(k)), k);
    EXPECT_EQ(ParentSlot(RightSlot(k)), k);
    EXPECT_TRUE(IsLeftChild(LeftSlot(k)));
    EXPECT_FALSE(IsLeftChild(RightSlot(k)));
    EXPECT_EQ(SlotDepth(LeftSlot(k)), SlotDepth(k) + 1);
    EXPECT_EQ(DividingAxis(k), SlotDepth(k) % 3);
  }
}

TEST(TreeSlots, DepthAndAxis) {
  EXPECT_EQ(SlotDepth(1), 0);
  EXPECT_EQ(SlotDepth(2), 1);
  EXPECT_EQ(SlotDepth(3), 1);
  EXPECT_EQ(SlotDepth(4), 2);
  EXPECT_EQ(SlotDepth(7), 2);
  EXPECT_EQ(SlotDepth(8), 3);
  EXPECT_EQ(DividingAxis(1), 0);  // x
  EXPECT_EQ(DividingAxis(2), 1);  // y
  EXPECT_EQ(DividingAxis(5), 2);  // z
  EXPECT_EQ(DividingAxis(9), 0);  // x again
}

TEST(TreeSlots, PathCodesAsInThePaper) {
  EXPECT_EQ(PathCode(1), "C");
  EXPECT_EQ(PathCode(2), "LC");
  EXPECT_EQ(PathCode(3), "RC");
  EXPECT_EQ(PathCode(5), "LRC");
  EXPECT_EQ(PathCode(6), "RLC");
  EXPECT_EQ(PathCode(15), "RRRC");
}

TEST(TreeSlots, AncestorRelation) {
  EXPECT_TRUE(IsAncestorOrSelf(1, 13));
  EXPECT_TRUE(IsAncestorOrSelf(3, 13));  // 13 -> 6 -> 3
  EXPECT_TRUE(IsAncestorOrSelf(6, 13));
  EXPECT_TRUE(IsAncestorOrSelf(13, 13));
  EXPECT_FALSE(IsAncestorOrSelf(2, 13));
  EXPECT_FALSE(IsAncestorOrSelf(13, 6));
}

TEST(TreeSlots, SubtreeSlotCountMatchesBruteForce) {
  for (uint64_t n = 1; n <= 70; ++n)
    for (Slot k = 1; k <= n; ++k) {
      uint64_t brute = 0;
      for (Slot j = 1; j <= n; ++j) brute += IsAncestorOrSelf(k, j);
      EXPECT_EQ(SubtreeSlotCount(k, n), brute) << "k=" << k << " n=" << n;
    }
}

}  // namespace
}  // namespace treeray
