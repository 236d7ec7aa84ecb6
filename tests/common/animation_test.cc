#include "common/animation.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace treeray {
namespace {

TEST(Animation, FramesMoveByTheDifferenceOfTheirPoses) {
  auto a = ParseAnimation(
      R"({"frames": 5, "objects": {"ball": {"keys": [{"frame": 1}, {"frame": 3, "translate": [2, 0, -4]}]}}})");
  ASSERT_TRUE(a.ok()) << a.status();
  // Frame 0 and 1 hold the first key (the identity): no edit.
  EXPECT_EQ(nlohmann::json::parse(FrameEdits(*a, 0, "{}"))["edits"].size(), 0u);
  EXPECT_EQ(nlohmann::json::parse(FrameEdits(*a, 1, "{}"))["edits"].size(), 0u);
  const auto f2 = nlohmann::json::parse(FrameEdits(*a, 2, "{}"));
  ASSERT_EQ(f2["edits"].size(), 1u);
  EXPECT_EQ(f2["edits"][0]["op"], "move");
  EXPECT_EQ(f2["edits"][0]["translate"], nlohmann::json({1.0, 0.0, -2.0}));
  // After the last key the pose holds.
  EXPECT_EQ(nlohmann::json::parse(FrameEdits(*a, 4, "{}"))["edits"].size(), 0u);
}

TEST(Animation, ARotationAboutItsPivotComposesToThePose) {
  auto a = ParseAnimation(
      R"({"frames": 3, "objects": {"m": {"pivot": [1, 0, 0], "keys": [{"frame": 0}, {"frame": 2, "rotate_deg": [0, 90, 0]}]}}})");
  ASSERT_TRUE(a.ok()) << a.status();
  // Two steps of 45 degrees: the pivot stays, a point at pivot + x goes to pivot - z.
  double p[3] = {2, 0, 0};
  for (int f = 1; f <= 2; ++f) {
    const auto e = nlohmann::json::parse(FrameEdits(*a, f, "{}"));
    ASSERT_EQ(e["edits"].size(), 1u);
    const auto& m = e["edits"][0]["transform"];
    ASSERT_EQ(m.size(), 16u);
    double q[3];
    for (int r = 0; r < 3; ++r)
      q[r] = m[4 * r].get<double>() * p[0] + m[4 * r + 1].get<double>() * p[1] +
             m[4 * r + 2].get<double>() * p[2] + m[4 * r + 3].get<double>();
    for (int r = 0; r < 3; ++r) p[r] = q[r];
  }
  EXPECT_NEAR(p[0], 1, 1e-12);
  EXPECT_NEAR(p[1], 0, 1e-12);
  EXPECT_NEAR(p[2], -1, 1e-12);
}

TEST(Animation, TheCameraPathKeepsTheScenesOtherFields) {
  auto a = ParseAnimation(
      R"({"frames": 3, "camera": {"keys": [{"frame": 0, "position": [0, 0, 4]}, {"frame": 2, "position": [0, 0, 8]}]}})");
  ASSERT_TRUE(a.ok()) << a.status();
  const std::string camera = R"({"position": [0, 0, 1], "look_at": [0, 0, 0], "vfov_deg": 30})";
  const auto f1 = nlohmann::json::parse(FrameEdits(*a, 1, camera));
  ASSERT_EQ(f1["edits"].size(), 1u);
  EXPECT_EQ(f1["edits"][0]["camera"]["position"], nlohmann::json({0.0, 0.0, 6.0}));
  EXPECT_EQ(f1["edits"][0]["camera"]["vfov_deg"], 30);
  EXPECT_EQ(f1["edits"][0]["camera"]["look_at"], nlohmann::json({0, 0, 0}));
}

TEST(Animation, ErrorsNameTheJsonPath) {
  const std::pair<const char*, const char*> bad[] = {
      {R"({"objects": {}})", "frames"},
      {R"({"frames": 0})", "frames"},
      {R"({"frames": 4, "spin": 1})", "spin: unknown key"},
      {R"({"frames": 4, "objects": {"b": {"keys": [{"frame": 2}, {"frame": 1}]}}})",
       "objects.b.keys[1].frame: keys must come in ascending frames"},
      {R"({"frames": 4, "objects": {"b": {"keys": [{"frame": 9}]}}})",
       "objects.b.keys[0].frame: 9 is not a frame"},
      {R"({"frames": 4, "objects": {"b": {"keys": [{"frame": 0, "translate": [1, 2]}]}}})",
       "objects.b.keys[0].translate: expected 3 numbers"},
      {R"({"frames": 4, "camera": {"keys": [{"frame": 0, "fov": 3}]}})",
       "camera.keys[0].fov: unknown key"},
      {"[", "animation: malformed JSON"},
  };
  for (const auto& [text, want] : bad) {
    auto a = ParseAnimation(text);
    ASSERT_FALSE(a.ok()) << text;
    EXPECT_NE(a.status().message().find(want), std::string::npos) << a.status() << " for " << text;
  }
}

}  // namespace
}  // namespace treeray
