#include "common/image_rows.h"

#include <gtest/gtest.h>

#include <random>

#include "common/image.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;

Image RandomImage(int w, int h) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.2, 1.3);  // beyond [0, 1] too
  Image img(w, h);
  for (Vec3& p : img.pixels) p = Vec3(u(rng), u(rng), u(rng));
  return img;
}

// Every format written row by row reads back as the whole-image writer's
// file does, pixel for pixel.
TEST(ImageRows, RowsWrittenInStripsReadBackAsTheWholeImage) {
  ScratchDir dir;
  const Image img = RandomImage(37, 29);
  for (const char* ext : {".f64", ".pfm", ".png", ".exr", ".jpg"}) {
    SCOPED_TRACE(ext);
    const std::string whole = dir.path() + "/whole" + ext, rows = dir.path() + "/rows" + ext;
    ASSERT_TRUE(WriteImage(img, whole).ok());
    auto w = ImageRowWriter::Open(rows, img.width, img.height);
    ASSERT_TRUE(w.ok()) << w.status();
    for (int y = 0; y < img.height; y += 5) {
      const int n = std::min(5, img.height - y);
      ASSERT_TRUE((*w)->Write(y, n, &img.pixels[static_cast<size_t>(y) * img.width]).ok());
    }
    ASSERT_TRUE((*w)->Close().ok());
    auto a = ReadImage(whole);
    auto b = ReadImage(rows);
    ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
    auto d = CompareImages(*a, *b, 0);
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->max_abs, 0);
  }
}

TEST(ImageRows, RowsOutOfOrderOrMissingAreRefused) {
  ScratchDir dir;
  const Image img = RandomImage(8, 6);
  auto w = ImageRowWriter::Open(dir.path() + "/a.pfm", 8, 6);
  ASSERT_TRUE(w.ok());
  EXPECT_FALSE((*w)->Write(2, 1, img.pixels.data()).ok());  // row 0 comes first
  ASSERT_TRUE((*w)->Write(0, 3, img.pixels.data()).ok());
  EXPECT_FALSE((*w)->Write(3, 4, img.pixels.data()).ok());  // past the last row
  EXPECT_FALSE((*w)->Close().ok());                         // rows 3..5 never came
  EXPECT_FALSE(ImageRowWriter::Open(dir.path() + "/a.bmp", 8, 6).ok());
  EXPECT_FALSE(ImageRowWriter::Open(dir.path() + "/no/such/dir/a.png", 8, 6).ok());
}

}  // namespace
}  // namespace treeray
