#include "coordinator/scene_document.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;

constexpr char kScene[] = R"({ "image": {"width": 4, "height": 3},
  "objects": [ {"type": "sphere", "name": "a", "center": [0, 0, 0], "radius": 1},
    {"type": "sphere", "center": [1, "}", 0], "radius": 1, "note": "a \"quoted\" ] name"},
    {"type": "box", "name": "b\u00e9", "min": [0, 0, 0], "max": [1, 1, 1]},
    {"type": "sphere", "name": "c", "center": [2, 0, 0], "radius": 1} ],
  "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "vfov_deg": 40} })";

nlohmann::json Written(const SceneDocument& doc) {
  std::stringstream out;
  EXPECT_TRUE(doc.Write(out).ok());
  return nlohmann::json::parse(out.str());
}

TEST(SceneDocument, IndexesObjectsAndNamesAndWritesTheFileBack) {
  ScratchDir dir;
  auto doc = SceneDocument::Index(dir.Write("s.json", kScene));
  ASSERT_TRUE(doc.ok()) << doc.status();
  EXPECT_EQ((*doc)->object_count(), 4u);
  EXPECT_EQ((*doc)->Find("a"), 0u);
  EXPECT_EQ((*doc)->Find("b\xc3\xa9"), 2u);  // the escape decoded
  EXPECT_EQ((*doc)->Find("c"), 3u);
  EXPECT_FALSE((*doc)->Find("nope").has_value());
  EXPECT_EQ(Written(**doc), nlohmann::json::parse(kScene));
  auto excerpt = (*doc)->Excerpt({1, 3});
  ASSERT_TRUE(excerpt.ok());
  const auto e = nlohmann::json::parse(*excerpt);
  ASSERT_EQ(e["objects"].size(), 2u);
  EXPECT_EQ(e["objects"][0]["note"], "a \"quoted\" ] name");
  EXPECT_EQ(e["objects"][1]["name"], "c");
  EXPECT_EQ(e["camera"]["vfov_deg"], 40);
}

TEST(SceneDocument, EditsAreKeptOverTheFile) {
  ScratchDir dir;
  auto doc = SceneDocument::Index(dir.Write("s.json", kScene));
  ASSERT_TRUE(doc.ok());
  // Excerpt {a, c}: a removed, c replaced, d inserted.
  SceneDocument::ExcerptEdit edit;
  edit.settings = R"("image": {"width": 8, "height": 6})";
  edit.origin = {1, -1};
  edit.text = {R"({"type": "sphere", "name": "c", "center": [3, 0, 0], "radius": 1})",
               R"({"type": "sphere", "name": "d", "center": [4, 0, 0], "radius": 1})"};
  edit.names = {"c", "d"};
  edit.excerpt_names = {"a", "c"};
  auto next = (*doc)->Edited({0, 3}, edit);
  EXPECT_FALSE(next->Find("a").has_value());
  EXPECT_EQ(next->Find("c"), 2u);
  EXPECT_EQ(next->Find("d"), 3u);
  const auto j = Written(*next);
  ASSERT_EQ(j["objects"].size(), 4u);
  EXPECT_EQ(j["objects"][0]["note"], "a \"quoted\" ] name");
  EXPECT_EQ(j["objects"][2]["center"][0], 3);
  EXPECT_EQ(j["objects"][3]["name"], "d");
  EXPECT_EQ(j["image"]["width"], 8);
  EXPECT_FALSE(j.contains("camera"));  // the settings are the edit's
  // The document before is unchanged.
  EXPECT_EQ(Written(**doc), nlohmann::json::parse(kScene));
}

TEST(SceneDocument, ABrokenFileFailsNamingTheByte) {
  ScratchDir dir;
  auto doc =
      SceneDocument::Index(dir.Write("s.json", R"({"objects": [{"type": "sphere", "name": "a)"));
  ASSERT_FALSE(doc.ok());
  EXPECT_NE(doc.status().message().find("at byte"), std::string::npos) << doc.status();
}

}  // namespace
}  // namespace treeray
