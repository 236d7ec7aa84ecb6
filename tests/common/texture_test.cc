#include "common/texture.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "common/image.h"
#include "common/optics.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;

// A w x h texture whose texel (x, y) has red x·16, green y·16, blue 200.
Texture Ramp(uint32_t w, uint32_t h, TextureWrap wu, TextureWrap wv) {
  Texture t;
  t.width = w;
  t.height = h;
  t.wrap_u = wu;
  t.wrap_v = wv;
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x)
      for (int v : {static_cast<int>(16 * x), static_cast<int>(16 * y), 200})
        t.texels.push_back(static_cast<uint8_t>(v));
  return t;
}

Vec3 Texel(const Texture& t, uint32_t x, uint32_t y) {
  const uint8_t* p = &t.texels[3 * (y * t.width + x)];
  return Vec3(SrgbToLinear(p[0] / 255.0), SrgbToLinear(p[1] / 255.0), SrgbToLinear(p[2] / 255.0));
}

TEST(Texture, ATexelsCentreGivesItsDecodedValue) {
  const Texture t = Ramp(8, 4, TextureWrap::kRepeat, TextureWrap::kRepeat);
  for (uint32_t y = 0; y < 4; ++y)
    for (uint32_t x = 0; x < 8; ++x) {
      const Vec3 s = SampleTexture(t, (x + 0.5) / 8, (y + 0.5) / 4);
      for (int c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(s[c], Texel(t, x, y)[c]) << x << "," << y;
    }
}

TEST(Texture, BetweenCentresTheWeightsAreBilinear) {
  const Texture t = Ramp(8, 4, TextureWrap::kRepeat, TextureWrap::kRepeat);
  // A quarter of the way from texel (2, 1) to (3, 2) on each axis.
  const Vec3 s = SampleTexture(t, (2.5 + 0.25) / 8, (1.5 + 0.25) / 4);
  const Vec3 want = 0.75 * 0.75 * Texel(t, 2, 1) + 0.25 * 0.75 * Texel(t, 3, 1) +
                    0.75 * 0.25 * Texel(t, 2, 2) + 0.25 * 0.25 * Texel(t, 3, 2);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(s[c], want[c], 1e-15);
}

TEST(Texture, WrapModesFollowGltf) {
  // Dyadic coordinates, exact in double, so that every reduction is exact.
  const Texture r = Ramp(8, 4, TextureWrap::kRepeat, TextureWrap::kRepeat);
  EXPECT_EQ(SampleTexture(r, 0.375, 0.625), SampleTexture(r, 2.375, -1.375));
  EXPECT_EQ(SampleTexture(r, 0.375, 0.625), SampleTexture(r, 1099511627776.375, 0.625));
  // At the left edge REPEAT blends in the last column.
  EXPECT_NE(SampleTexture(r, 0, 0.625), SampleTexture(r, 0.0625, 0.625));

  const Texture c = Ramp(8, 4, TextureWrap::kClampToEdge, TextureWrap::kClampToEdge);
  EXPECT_EQ(SampleTexture(c, -5, 0.625), Texel(c, 0, 2));
  EXPECT_EQ(SampleTexture(c, 7, -3), Texel(c, 7, 0));
  EXPECT_EQ(SampleTexture(c, 1e300, 1e300), Texel(c, 7, 3));

  const Texture m = Ramp(8, 4, TextureWrap::kMirroredRepeat, TextureWrap::kMirroredRepeat);
  EXPECT_EQ(SampleTexture(m, 1.25, 0.625), SampleTexture(m, 0.75, 0.625));
  EXPECT_EQ(SampleTexture(m, -0.25, 0.625), SampleTexture(m, 0.25, 0.625));
  EXPECT_EQ(SampleTexture(m, 2.25, 0.625), SampleTexture(m, 0.25, 0.625));
  // At u = 0 a mirror meets itself: the first column, unblended.
  EXPECT_EQ(SampleTexture(m, 0, 0.625), Texel(m, 0, 2));
}

TEST(Texture, RepeatAtTheEdgeBlendsBothEnds) {
  const Texture r = Ramp(8, 4, TextureWrap::kRepeat, TextureWrap::kRepeat);
  const Vec3 s = SampleTexture(r, 0, 0.625);
  const Vec3 want = 0.5 * Texel(r, 7, 2) + 0.5 * Texel(r, 0, 2);
  for (int c = 0; c < 3; ++c) EXPECT_DOUBLE_EQ(s[c], want[c]);
}

TEST(Texture, CheckRefusesWrongSizes) {
  Texture t = Ramp(4, 4, TextureWrap::kRepeat, TextureWrap::kRepeat);
  EXPECT_TRUE(CheckTexture(t, "t").ok());
  t.texels.pop_back();
  EXPECT_FALSE(CheckTexture(t, "t").ok());
  Texture big;
  big.width = 1u << 14;
  big.height = 1u << 14;
  const absl::Status st = CheckTexture(big, "images[2]");
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("images[2]"), std::string::npos) << st;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

TEST(Texture, PngAndJpegDecodeToTheirStoredBytes) {
  ScratchDir dir;
  Image img(6, 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 6; ++x) img.at(x, y) = Vec3(x / 5.0, y / 2.0, 0.25);
  ASSERT_TRUE(WriteImage(img, dir.path() + "/a.png").ok());
  auto png = DecodeRgb8(ReadFile(dir.path() + "/a.png"), kMaxTextureTexels);
  ASSERT_TRUE(png.ok()) << png.status();
  ASSERT_EQ(png->width, 6);
  ASSERT_EQ(png->height, 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 6; ++x)
      for (int c = 0; c < 3; ++c)
        EXPECT_EQ(png->rgb[3 * (y * 6 + x) + c],
                  std::lround(255 * LinearToSrgb(std::clamp(img.at(x, y)[c], 0.0, 1.0))));
  ASSERT_TRUE(WriteImage(img, dir.path() + "/a.jpg").ok());
  auto jpg = DecodeRgb8(ReadFile(dir.path() + "/a.jpg"), kMaxTextureTexels);
  ASSERT_TRUE(jpg.ok()) << jpg.status();
  EXPECT_EQ(jpg->width, 6);
  EXPECT_EQ(jpg->height, 3);
  EXPECT_EQ(jpg->rgb.size(), 6u * 3 * 3);
}

// PNG's chunk CRC (ISO 3309), bit by bit.
uint32_t Crc32(const std::string& bytes) {
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char b : bytes) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return c ^ 0xFFFFFFFFu;
}

TEST(Texture, HostileImagesAreRefusedBeforeTheirPixelsAreRead) {
  ScratchDir dir;
  Image img(64, 64);
  ASSERT_TRUE(WriteImage(img, dir.path() + "/b.png").ok());
  const std::string bytes = ReadFile(dir.path() + "/b.png");
  // 4096 texels allowed: 64 x 64 fits, 63 x 63 would not be enough.
  EXPECT_TRUE(DecodeRgb8(bytes, 4096).ok());
  auto small = DecodeRgb8(bytes, 4095);
  ASSERT_FALSE(small.ok());
  EXPECT_NE(small.status().message().find("more than the 4095"), std::string::npos)
      << small.status();
  // A header claiming 2^15 x 2^15 texels (its CRC put right): refused, not allocated.
  std::string huge = bytes;
  for (int k = 0; k < 2; ++k) {
    const uint32_t v = 1u << 15;
    for (int b = 0; b < 4; ++b)
      huge[16 + 4 * k + b] = static_cast<char>((v >> (24 - 8 * b)) & 0xFF);
  }
  const uint32_t crc = Crc32(huge.substr(12, 17));
  for (int b = 0; b < 4; ++b) huge[29 + b] = static_cast<char>((crc >> (24 - 8 * b)) & 0xFF);
  auto h = DecodeRgb8(huge, kMaxTextureTexels);
  ASSERT_FALSE(h.ok());
  EXPECT_NE(h.status().message().find("more than the"), std::string::npos) << h.status();
  EXPECT_FALSE(DecodeRgb8("GIF89a....", kMaxTextureTexels).ok());
  EXPECT_FALSE(DecodeRgb8(bytes.substr(0, 40), kMaxTextureTexels).ok());
}

// KHR_texture_transform's matrix: scale first, then rotation, then offset,
// the rotation turning as the Khronos sample TextureTransformTest.gltf
// shows it (its arrows point at the green markers with this sign).
TEST(UvTransform, OffsetRotationAndScaleComposeAsTheExtensionSays) {
  EXPECT_TRUE(UvTransform{}.identity());
  EXPECT_TRUE(UvTransform::FromOffsetRotationScale(0, 0, 0, 1, 1).identity());
  using UV = std::array<double, 2>;
  const UvTransform offset = UvTransform::FromOffsetRotationScale(0.5, 0.25, 0, 1, 1);
  EXPECT_EQ(offset.Apply(UV{0.25, 0.5}), (UV{0.75, 0.75}));
  const UvTransform scale_then_offset = UvTransform::FromOffsetRotationScale(0.5, 0.25, 0, 2, 3);
  EXPECT_EQ(scale_then_offset.Apply(UV{1, 1}), (UV{2.5, 3.25}));
  // A quarter turn takes u's axis to -v's and v's to u's.
  const UvTransform quarter = UvTransform::FromOffsetRotationScale(0, 0, M_PI / 2, 1, 1);
  const UV u = quarter.Apply(UV{1, 0}), v = quarter.Apply(UV{0, 1});
  EXPECT_NEAR(u[0], 0, 1e-15);
  EXPECT_EQ(u[1], -1);
  EXPECT_EQ(v[0], 1);
  EXPECT_NEAR(v[1], 0, 1e-15);
  // Scale is applied before the turn: (2, 0) scaled by (0.5, 4) is (1, 0).
  const UvTransform turned = UvTransform::FromOffsetRotationScale(0, 0, M_PI / 2, 0.5, 4);
  const UV w = turned.Apply(UV{2, 0});
  EXPECT_NEAR(w[0], 0, 1e-15);
  EXPECT_EQ(w[1], -1);
}

}  // namespace
}  // namespace treeray
