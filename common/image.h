// A linear-RGB image (the film a frame is assembled into) and its files:
// PNG/JPEG as 8-bit sRGB, EXR/PFM as linear float, through OpenImageIO in
// a module loaded on first use (common/image_io_module.h); PNG (libpng)
// and PFM are written here.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/geometry.h"

namespace treeray {

struct Image {
  int width = 0;
  int height = 0;
  std::vector<Vec3> pixels;  // row-major, row 0 at the top

  Image() = default;
  Image(int w, int h) : width(w), height(h), pixels(static_cast<size_t>(w) * h, Vec3(0)) {}
  Vec3& at(int x, int y) { return pixels[static_cast<size_t>(y) * width + x]; }
  const Vec3& at(int x, int y) const { return pixels[static_cast<size_t>(y) * width + x]; }
};

// The 8-bit value the spec asks for: round(255 * sRGB(clamp(L, 0, 1))).
unsigned char EncodeSrgb8(double linear);
// The same from the formula, a pow per call: what EncodeSrgb8 must equal.
unsigned char EncodeSrgb8ByFormula(double linear);

// Checks that `path` has an extension we can write, before any work:
// .png/.jpg (8-bit sRGB), .exr/.pfm (linear float) or .f64 (the linear
// doubles as rendered, raw: what a bit-for-bit comparison reads).
absl::Status CheckOutputPath(const std::string& path);
absl::Status WriteImage(const Image& image, const std::string& path);
// A .exr or .jpg file the image-file module writes a block of rows at a
// time, top row first (common/image_rows.h streams frames through it): the
// same pixels WriteImage writes, and no whole image held.
class ModuleImageRows {
 public:
  static absl::StatusOr<std::unique_ptr<ModuleImageRows>> Open(const std::string& path, int width,
                                                               int height);
  ~ModuleImageRows();  // a file not closed is closed, its error lost
  ModuleImageRows(const ModuleImageRows&) = delete;
  ModuleImageRows& operator=(const ModuleImageRows&) = delete;
  // Rows [first_row, first_row + rows), row-major.
  absl::Status Write(int first_row, int rows, const Vec3* pixels);
  absl::Status Close();

 private:
  ModuleImageRows(std::string path, int width, bool eight_bit, void* file)
      : path_(std::move(path)), width_(width), eight_bit_(eight_bit), file_(file) {}
  const std::string path_;
  const int width_;
  const bool eight_bit_;
  void* file_;  // the module's; null once closed
};

// Loads the image-file module on a thread of its own, so that a process
// that will write an image has it by then. A process that called it calls
// AwaitImageIo before it exits (the loader must not be mid-way through
// the module's constructors while exit runs destructors).
void PreloadImageIo();
void AwaitImageIo();
// Reads an image back as linear RGB (8-bit files are decoded from sRGB).
absl::StatusOr<Image> ReadImage(const std::string& path);

// An image file's 8-bit RGB values as stored, top row first.
struct Rgb8Image {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;  // width x height x 3
};
// Decodes a PNG or JPEG file held in memory (told apart by their
// signatures): PNG through libpng, JPEG through the image-file module.
// Alpha is dropped and grey replicated. An image of more than
// `max_texels` texels is refused before its pixels are read.
absl::StatusOr<Rgb8Image> DecodeRgb8(std::string_view bytes, uint64_t max_texels);

struct ImageDifference {
  double rmse = 0;                // over all channels, linear
  double psnr = 0;                // dB, peak 1.0
  double max_abs = 0;             // largest channel difference
  double differing_fraction = 0;  // pixels with any channel differing by > threshold
  // Channels where either side is NaN or an infinity the other lacks:
  // each makes its pixel differ, max_abs and rmse infinite.
  size_t non_finite = 0;
};
absl::StatusOr<ImageDifference> CompareImages(const Image& a, const Image& b,
                                              double threshold = 1.0 / 255);
// Compares after clamping to [0,1] (what an 8-bit file can show).
absl::StatusOr<ImageDifference> CompareImagesClamped(const Image& a, const Image& b,
                                                     double threshold = 1.0 / 255);

}  // namespace treeray
