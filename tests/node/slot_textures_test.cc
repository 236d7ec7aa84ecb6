#include "node/slot_textures.h"

#include <gtest/gtest.h>

namespace treeray {
namespace {

std::shared_ptr<const Texture> Tex(uint32_t w) {
  auto t = std::make_shared<Texture>();
  t->width = w;
  t->height = 1;
  t->texels.assign(3 * w, 7);
  return t;
}

TEST(SlotTextures, UsedFollowsTheMaterialsOfTheElementsHeld) {
  std::vector<Material> materials(4);
  materials[1].base_map = 2;
  materials[2].emission_map = 0;
  materials[2].base_map = 2;
  materials[3].base_map = 1;  // no element of it below
  ElementStore a, b;
  Element e;
  e.kind = ElementKind::kSphere;
  e.radius = 1;
  e.material = 1;
  a.Add(0, e);
  e.material = 0;
  a.Add(1, e);
  EXPECT_EQ(SlotTextures::Used(materials, {&a}), (std::vector<uint32_t>{2}));
  e.material = 2;
  b.Add(2, e);
  EXPECT_EQ(SlotTextures::Used(materials, {&a, &b, nullptr}), (std::vector<uint32_t>{0, 2}));
  EXPECT_TRUE(SlotTextures::Used(materials, {}).empty());
}

TEST(SlotTextures, ASlotTakesOnlyWhatItUsesAndLacksAndDropsWhatItStopsUsing) {
  SlotTextures t;
  t.Configure(/*scene_version=*/5, /*texture_count=*/3);
  EXPECT_EQ(t.Settle({0, 2}), (std::vector<uint32_t>{0, 2}));
  EXPECT_TRUE(t.Wanted(0));
  EXPECT_FALSE(t.Wanted(1));  // not used: a caller cannot make the slot hold it
  EXPECT_FALSE(t.Put(1, Tex(4)).ok());
  EXPECT_FALSE(t.Put(7, Tex(4)).ok());
  EXPECT_FALSE(t.ForFrame({0, 2}).ok());  // a frame cannot start without them
  ASSERT_TRUE(t.Put(0, Tex(4)).ok());
  ASSERT_TRUE(t.Put(2, Tex(2)).ok());
  EXPECT_FALSE(t.Put(2, Tex(2)).ok());  // held already
  EXPECT_EQ(t.held(), 2u);
  EXPECT_EQ(t.bytes(), 18u);
  auto set = t.ForFrame({0, 2});
  ASSERT_TRUE(set.ok()) << set.status();
  EXPECT_TRUE((**set)[0] && !(**set)[1] && (**set)[2]);
  // An edit moved the textured elements away: what is no longer used goes.
  EXPECT_TRUE(t.Settle({2}).empty());
  EXPECT_EQ(t.held(), 1u);
  EXPECT_EQ(t.bytes(), 6u);
  // The same scene placed again keeps them; another scene drops them.
  t.Configure(5, 3);
  EXPECT_EQ(t.held(), 1u);
  t.Configure(6, 3);
  EXPECT_EQ(t.held(), 0u);
}

}  // namespace
}  // namespace treeray
