// Image I/O is kept in this file alone: OpenImageIO 2.4's headers break
// protobuf 3.21's when both are in one translation unit.
#include "common/image.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/optics.h"

namespace treeray {
namespace {

enum class Kind { kEightBit, kFloat, kUnknown };

Kind KindOf(const std::string& path) {
  const std::string p = absl::AsciiStrToLower(path);
  if (absl::EndsWith(p, ".png") || absl::EndsWith(p, ".jpg") || absl::EndsWith(p, ".jpeg"))
    return Kind::kEightBit;
  if (absl::EndsWith(p, ".exr") || absl::EndsWith(p, ".pfm")) return Kind::kFloat;
  return Kind::kUnknown;
}

double SrgbToLinear(double s) {
  return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
}

// OpenImageIO 2.4 reads PFM but has no PFM writer, so this one is ours:
// "PF", size, scale -1 (little-endian), rows bottom to top, RGB float.
absl::Status WritePfm(const Image& image, const std::string& path) {
  std::ofstream out(path, std::ios::binary);
  out << "PF\n" << image.width << " " << image.height << "\n-1.0\n";
  std::vector<float> row(3 * static_cast<size_t>(image.width));
  for (int y = image.height - 1; y >= 0; --y) {
    for (int x = 0; x < image.width; ++x)
      for (int c = 0; c < 3; ++c) row[3 * x + c] = static_cast<float>(image.at(x, y)[c]);
    out.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size() * sizeof(float)));
  }
  if (!out) return absl::InternalError(absl::StrCat(path, ": cannot write PFM"));
  return absl::OkStatus();
}

}  // namespace

unsigned char EncodeSrgb8(double linear) {
  const double c = std::clamp(std::isnan(linear) ? 0.0 : linear, 0.0, 1.0);
  return static_cast<unsigned char>(std::lround(255.0 * LinearToSrgb(c)));
}

absl::Status CheckOutputPath(const std::string& path) {
  if (KindOf(path) == Kind::kUnknown)
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": unsupported output format (use .png, .jpg, .exr or .pfm)"));
  return absl::OkStatus();
}

absl::Status WriteImage(const Image& image, const std::string& path) {
  const Kind kind = KindOf(path);
  if (kind == Kind::kUnknown) return CheckOutputPath(path);
  if (absl::EndsWith(absl::AsciiStrToLower(path), ".pfm")) return WritePfm(image, path);
  auto out = OIIO::ImageOutput::create(path);
  if (!out) return absl::InternalError(absl::StrCat(path, ": ", OIIO::geterror()));
  const size_t n = image.pixels.size();
  if (kind == Kind::kEightBit) {
    std::vector<unsigned char> buf(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = EncodeSrgb8(image.pixels[i][c]);
    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::UINT8);
    spec.attribute("oiio:ColorSpace", "sRGB");
    if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::UINT8, buf.data()))
      return absl::InternalError(absl::StrCat(path, ": ", out->geterror()));
  } else {
    std::vector<float> buf(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = static_cast<float>(image.pixels[i][c]);
    OIIO::ImageSpec spec(image.width, image.height, 3, OIIO::TypeDesc::FLOAT);
    spec.channelnames = {"R", "G", "B"};
    if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, buf.data()))
      return absl::InternalError(absl::StrCat(path, ": ", out->geterror()));
  }
  if (!out->close()) return absl::InternalError(absl::StrCat(path, ": ", out->geterror()));
  return absl::OkStatus();
}

absl::StatusOr<Image> ReadImage(const std::string& path) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": ", OIIO::geterror()));
  const OIIO::ImageSpec& spec = in->spec();
  if (spec.nchannels < 3) return absl::InvalidArgumentError(absl::StrCat(path, ": fewer than 3 channels"));
  std::vector<float> buf(static_cast<size_t>(spec.width) * spec.height * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, buf.data()))
    return absl::InternalError(absl::StrCat(path, ": ", in->geterror()));
  const bool eight_bit = spec.format == OIIO::TypeDesc::UINT8;
  Image img(spec.width, spec.height);
  for (size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const double x = buf[i * spec.nchannels + c];
      img.pixels[i][c] = eight_bit ? SrgbToLinear(x) : x;
    }
  return img;
}

namespace {
absl::StatusOr<ImageDifference> Compare(const Image& a, const Image& b, double threshold,
                                        bool clamp) {
  if (a.width != b.width || a.height != b.height)
    return absl::InvalidArgumentError(absl::StrCat("image sizes differ: ", a.width, "x", a.height,
                                                   " vs ", b.width, "x", b.height));
  ImageDifference d;
  double sum = 0;
  size_t differing = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) {
    bool differs = false;
    for (int c = 0; c < 3; ++c) {
      double x = a.pixels[i][c], y = b.pixels[i][c];
      if (clamp) {
        x = std::clamp(x, 0.0, 1.0);
        y = std::clamp(y, 0.0, 1.0);
      }
      const double e = std::abs(x - y);
      sum += e * e;
      d.max_abs = std::max(d.max_abs, e);
      differs = differs || e > threshold;
    }
    differing += differs;
  }
  const double n = std::max<size_t>(1, a.pixels.size());
  d.rmse = std::sqrt(sum / (3 * n));
  d.psnr = d.rmse > 0 ? 20 * std::log10(1.0 / d.rmse) : std::numeric_limits<double>::infinity();
  d.differing_fraction = differing / n;
  return d;
}
}  // namespace

absl::StatusOr<ImageDifference> CompareImages(const Image& a, const Image& b, double threshold) {
  return Compare(a, b, threshold, false);
}
absl::StatusOr<ImageDifference> CompareImagesClamped(const Image& a, const Image& b,
                                                     double threshold) {
  return Compare(a, b, threshold, true);
}

}  // namespace treeray
