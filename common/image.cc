#include "common/image.h"

#include <dlfcn.h>
#include <png.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/image_io_module.h"
#include "common/optics.h"

namespace treeray {
namespace {

// The image-file module, loaded once: from $TREERAY_IMAGE_IO when it is
// set, else beside the running executable, else wherever the dynamic
// loader finds it.
struct ImageIo {
  decltype(&treeray_image_write) write = nullptr;
  decltype(&treeray_image_read) read = nullptr;
  decltype(&treeray_image_free) release = nullptr;
  decltype(&treeray_image_open_rows) open_rows = nullptr;
  decltype(&treeray_image_write_rows) write_rows = nullptr;
  decltype(&treeray_image_close_rows) close_rows = nullptr;
  decltype(&treeray_image_decode_rgb8) decode_rgb8 = nullptr;  // null in an older module
  std::string error;                                           // why it could not be loaded
};

const ImageIo& LoadImageIo() {
  static ImageIo& io = *new ImageIo();  // never destroyed: a preload may outlive statics
  static std::once_flag once;
  std::call_once(once, [] {
    constexpr const char* kName = "libtreeray_image_io.so";
    std::vector<std::string> tries;
    if (const char* env = std::getenv("TREERAY_IMAGE_IO"); env != nullptr && *env != '\0') {
      tries.push_back(env);  // said where: only there
    } else {
      std::error_code ec;
      const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
      if (!ec) tries.push_back((exe.parent_path() / kName).string());
      tries.push_back(kName);
    }
    void* handle = nullptr;
    for (const std::string& t : tries) {
      handle = dlopen(t.c_str(), RTLD_NOW | RTLD_LOCAL);
      if (handle != nullptr) break;
      const char* why = dlerror();
      io.error = absl::StrCat("image files: cannot load ", t, ": ",
                              why != nullptr ? why : "unknown error");
    }
    if (handle == nullptr) return;
    io.write =
        reinterpret_cast<decltype(&treeray_image_write)>(dlsym(handle, "treeray_image_write"));
    io.read = reinterpret_cast<decltype(&treeray_image_read)>(dlsym(handle, "treeray_image_read"));
    io.release =
        reinterpret_cast<decltype(&treeray_image_free)>(dlsym(handle, "treeray_image_free"));
    io.open_rows = reinterpret_cast<decltype(&treeray_image_open_rows)>(
        dlsym(handle, "treeray_image_open_rows"));
    io.write_rows = reinterpret_cast<decltype(&treeray_image_write_rows)>(
        dlsym(handle, "treeray_image_write_rows"));
    io.close_rows = reinterpret_cast<decltype(&treeray_image_close_rows)>(
        dlsym(handle, "treeray_image_close_rows"));
    io.decode_rgb8 = reinterpret_cast<decltype(&treeray_image_decode_rgb8)>(
        dlsym(handle, "treeray_image_decode_rgb8"));
    if (io.write == nullptr || io.read == nullptr || io.release == nullptr ||
        io.open_rows == nullptr || io.write_rows == nullptr || io.close_rows == nullptr) {
      io.write = nullptr;
      io.error = "image files: the module lacks its functions (an older libtreeray_image_io.so?)";
    }
  });
  return io;
}

enum class Kind { kEightBit, kFloat, kUnknown };

Kind KindOf(const std::string& path) {
  const std::string p = absl::AsciiStrToLower(path);
  if (absl::EndsWith(p, ".png") || absl::EndsWith(p, ".jpg") || absl::EndsWith(p, ".jpeg"))
    return Kind::kEightBit;
  if (absl::EndsWith(p, ".exr") || absl::EndsWith(p, ".pfm") || absl::EndsWith(p, ".f64"))
    return Kind::kFloat;
  return Kind::kUnknown;
}

// The image exactly as rendered, for comparisons bit for bit (a float
// format rounds): "TRF64\n", "W H\n", then W·H·3 little-endian doubles,
// rows top to bottom.
constexpr char kF64Magic[] = "TRF64\n";

absl::Status WriteF64(const Image& image, const std::string& path) {
  std::ofstream out(path, std::ios::binary);
  out << kF64Magic << image.width << " " << image.height << "\n";
  for (const Vec3& p : image.pixels)
    for (int c = 0; c < 3; ++c) {
      const double v = p[c];
      out.write(reinterpret_cast<const char*>(&v), sizeof v);
    }
  if (!out) return absl::InternalError(absl::StrCat(path, ": cannot write the double image"));
  return absl::OkStatus();
}

absl::StatusOr<Image> ReadF64(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot read"));
  std::string magic(sizeof kF64Magic - 1, '\0');
  in.read(magic.data(), static_cast<std::streamsize>(magic.size()));
  int width = 0, height = 0;
  if (magic != kF64Magic || !(in >> width >> height) || in.get() != '\n' || width < 1 ||
      height < 1 || width > 65536 || height > 65536)
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a treeray double image (TRF64)"));
  Image img(width, height);
  for (Vec3& p : img.pixels)
    for (int c = 0; c < 3; ++c) {
      double v = 0;
      if (!in.read(reinterpret_cast<char*>(&v), sizeof v))
        return absl::InvalidArgumentError(absl::StrCat(path, ": the double image ends early"));
      p[c] = v;
    }
  return img;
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
    out.write(reinterpret_cast<const char*>(row.data()),
              static_cast<std::streamsize>(row.size() * sizeof(float)));
  }
  if (!out) return absl::InternalError(absl::StrCat(path, ": cannot write PFM"));
  return absl::OkStatus();
}

// PNG through libpng's simplified API: the format a render is most often
// written in, without the image-file module's start-up (a small render
// took longer to load OpenImageIO than to trace).
absl::Status WritePng(const std::vector<unsigned char>& rgb, int width, int height,
                      const std::string& path) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(width);
  png.height = static_cast<png_uint_32>(height);
  png.format = PNG_FORMAT_RGB;  // 8-bit, sRGB-encoded
  if (png_image_write_to_file(&png, path.c_str(), 0, rgb.data(), 0, nullptr) == 0) {
    const std::string why = png.message;
    png_image_free(&png);
    return absl::InternalError(absl::StrCat(path, ": cannot write PNG: ", why));
  }
  return absl::OkStatus();
}

}  // namespace

namespace {

long SrgbCode(double c) { return std::lround(255.0 * LinearToSrgb(c)); }

// steps[k]: the least linear value in [0, 1] whose code exceeds k, bisected
// to adjacent doubles on the formula itself, so that counting the steps at
// or below a value gives the formula's code without a pow per channel.
const std::array<double, 255>& SrgbSteps() {
  static const std::array<double, 255> steps = [] {
    std::array<double, 255> at{};
    for (int k = 0; k < 255; ++k) {
      double lo = k == 0 ? 0.0 : at[k - 1], hi = 1.0;  // code(lo) <= k < code(hi)
      if (SrgbCode(lo) > k) {
        at[k] = lo;
        continue;
      }
      for (;;) {
        const double mid = lo + (hi - lo) / 2;
        if (mid <= lo || mid >= hi) break;
        (SrgbCode(mid) > k ? hi : lo) = mid;
      }
      at[k] = hi;
    }
    return at;
  }();
  return steps;
}

}  // namespace

unsigned char EncodeSrgb8(double linear) {
  const double c = std::clamp(std::isnan(linear) ? 0.0 : linear, 0.0, 1.0);
  const std::array<double, 255>& steps = SrgbSteps();
  return static_cast<unsigned char>(std::upper_bound(steps.begin(), steps.end(), c) -
                                    steps.begin());
}

unsigned char EncodeSrgb8ByFormula(double linear) {
  const double c = std::clamp(std::isnan(linear) ? 0.0 : linear, 0.0, 1.0);
  return static_cast<unsigned char>(SrgbCode(c));
}

absl::Status CheckOutputPath(const std::string& path) {
  if (KindOf(path) == Kind::kUnknown)
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": unsupported output format (use .png, .jpg, .exr, .pfm or .f64)"));
  return absl::OkStatus();
}

absl::Status WriteImage(const Image& image, const std::string& path) {
  const Kind kind = KindOf(path);
  if (kind == Kind::kUnknown) return CheckOutputPath(path);
  const std::string lower = absl::AsciiStrToLower(path);
  if (absl::EndsWith(lower, ".pfm")) return WritePfm(image, path);
  if (absl::EndsWith(lower, ".f64")) return WriteF64(image, path);
  if (absl::EndsWith(lower, ".png")) {
    std::vector<unsigned char> buf(3 * image.pixels.size());
    for (size_t i = 0; i < image.pixels.size(); ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = EncodeSrgb8(image.pixels[i][c]);
    return WritePng(buf, image.width, image.height, path);
  }
  const ImageIo& io = LoadImageIo();
  if (io.write == nullptr) return absl::InternalError(absl::StrCat(path, ": ", io.error));
  const size_t n = image.pixels.size();
  char error[512] = "";
  int failed = 0;
  if (kind == Kind::kEightBit) {
    std::vector<unsigned char> buf(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = EncodeSrgb8(image.pixels[i][c]);
    failed =
        io.write(path.c_str(), image.width, image.height, buf.data(), nullptr, error, sizeof error);
  } else {
    std::vector<float> buf(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = static_cast<float>(image.pixels[i][c]);
    failed =
        io.write(path.c_str(), image.width, image.height, nullptr, buf.data(), error, sizeof error);
  }
  if (failed != 0) return absl::InternalError(absl::StrCat(path, ": ", error));
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ModuleImageRows>> ModuleImageRows::Open(const std::string& path,
                                                                       int width, int height) {
  const Kind kind = KindOf(path);
  if (kind == Kind::kUnknown) return CheckOutputPath(path);
  const ImageIo& io = LoadImageIo();
  if (io.open_rows == nullptr) return absl::InternalError(absl::StrCat(path, ": ", io.error));
  char error[512] = "";
  void* file = io.open_rows(path.c_str(), width, height, kind == Kind::kEightBit ? 1 : 0, error,
                            sizeof error);
  if (file == nullptr) return absl::InternalError(absl::StrCat(path, ": ", error));
  return std::unique_ptr<ModuleImageRows>(
      new ModuleImageRows(path, width, kind == Kind::kEightBit, file));
}

ModuleImageRows::~ModuleImageRows() {
  if (file_ != nullptr) {
    char error[512] = "";
    LoadImageIo().close_rows(file_, error, sizeof error);
  }
}

absl::Status ModuleImageRows::Write(int first_row, int rows, const Vec3* pixels) {
  if (file_ == nullptr) return absl::InternalError(absl::StrCat(path_, ": already closed"));
  const size_t n = static_cast<size_t>(rows) * width_;
  char error[512] = "";
  int failed = 0;
  // The same conversions as WriteImage's, one block at a time.
  if (eight_bit_) {
    std::vector<unsigned char> buf(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = EncodeSrgb8(pixels[i][c]);
    failed =
        LoadImageIo().write_rows(file_, first_row, rows, buf.data(), nullptr, error, sizeof error);
  } else {
    std::vector<float> buf(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int c = 0; c < 3; ++c) buf[3 * i + c] = static_cast<float>(pixels[i][c]);
    failed =
        LoadImageIo().write_rows(file_, first_row, rows, nullptr, buf.data(), error, sizeof error);
  }
  if (failed != 0) return absl::InternalError(absl::StrCat(path_, ": ", error));
  return absl::OkStatus();
}

absl::Status ModuleImageRows::Close() {
  if (file_ == nullptr) return absl::OkStatus();
  char error[512] = "";
  const int failed = LoadImageIo().close_rows(file_, error, sizeof error);
  file_ = nullptr;
  if (failed != 0) return absl::InternalError(absl::StrCat(path_, ": ", error));
  return absl::OkStatus();
}

namespace {
std::mutex preload_mu;
std::thread* preload = nullptr;  // started once, joined by AwaitImageIo
}  // namespace

void PreloadImageIo() {
  std::lock_guard<std::mutex> lock(preload_mu);
  if (preload == nullptr) preload = new std::thread([] { LoadImageIo(); });
}

void AwaitImageIo() {
  std::lock_guard<std::mutex> lock(preload_mu);
  if (preload != nullptr && preload->joinable()) preload->join();
}

absl::StatusOr<Image> ReadImage(const std::string& path) {
  if (absl::EndsWith(absl::AsciiStrToLower(path), ".f64")) return ReadF64(path);
  const ImageIo& io = LoadImageIo();
  if (io.read == nullptr) return absl::InternalError(absl::StrCat(path, ": ", io.error));
  int width = 0, height = 0, channels = 0, eight_bit = 0;
  float* buf = nullptr;
  char error[512] = "";
  if (io.read(path.c_str(), &width, &height, &channels, &eight_bit, &buf, error, sizeof error) != 0)
    return absl::NotFoundError(absl::StrCat(path, ": ", error));
  struct Release {
    const ImageIo& io;
    float* p;
    ~Release() { io.release(p); }
  } release{io, buf};
  if (channels < 3)
    return absl::InvalidArgumentError(absl::StrCat(path, ": fewer than 3 channels"));
  Image img(width, height);
  for (size_t i = 0; i < img.pixels.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      const double x = buf[i * channels + c];
      img.pixels[i][c] = eight_bit ? SrgbToLinear(x) : x;
    }
  return img;
}

namespace {

absl::StatusOr<Rgb8Image> DecodePng(std::string_view bytes, uint64_t max_texels) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  if (png_image_begin_read_from_memory(&png, bytes.data(), bytes.size()) == 0)
    return absl::InvalidArgumentError(absl::StrCat("PNG: ", png.message));
  struct Free {
    png_image* p;
    ~Free() { png_image_free(p); }
  } free_png{&png};
  if (static_cast<uint64_t>(png.width) * png.height > max_texels)
    return absl::InvalidArgumentError(absl::StrCat("PNG: ", png.width, " x ", png.height,
                                                   " texels: more than the ", max_texels,
                                                   " a texture may have"));
  // Read with alpha and drop it: without, libpng would composite onto a
  // background, where an opaque material ignores alpha.
  png.format = PNG_FORMAT_RGBA;
  std::vector<uint8_t> rgba(PNG_IMAGE_SIZE(png));
  if (png_image_finish_read(&png, nullptr, rgba.data(), 0, nullptr) == 0)
    return absl::InvalidArgumentError(absl::StrCat("PNG: ", png.message));
  Rgb8Image out;
  out.width = static_cast<int>(png.width);
  out.height = static_cast<int>(png.height);
  const size_t texels = static_cast<size_t>(png.width) * png.height;
  out.rgb.resize(texels * 3);
  for (size_t i = 0; i < texels; ++i)
    for (int c = 0; c < 3; ++c) out.rgb[3 * i + c] = rgba[4 * i + c];
  return out;
}

absl::StatusOr<Rgb8Image> DecodeJpeg(std::string_view bytes, uint64_t max_texels) {
  const ImageIo& io = LoadImageIo();
  if (io.decode_rgb8 == nullptr)
    return absl::InternalError(absl::StrCat(
        "JPEG: ", io.error.empty() ? "the image-file module cannot decode" : io.error));
  int width = 0, height = 0;
  unsigned char* rgb = nullptr;
  char error[512] = "";
  if (io.decode_rgb8(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), "jpg",
                     max_texels, &width, &height, &rgb, error, sizeof error) != 0)
    return absl::InvalidArgumentError(absl::StrCat("JPEG: ", error));
  Rgb8Image out;
  out.width = width;
  out.height = height;
  out.rgb.assign(rgb, rgb + static_cast<size_t>(width) * height * 3);
  std::free(rgb);
  return out;
}

}  // namespace

absl::StatusOr<Rgb8Image> DecodeRgb8(std::string_view bytes, uint64_t max_texels) {
  if (bytes.size() >= 8 && bytes.substr(0, 8) == std::string_view("\x89PNG\r\n\x1a\n", 8))
    return DecodePng(bytes, max_texels);
  if (bytes.size() >= 3 && static_cast<uint8_t>(bytes[0]) == 0xFF &&
      static_cast<uint8_t>(bytes[1]) == 0xD8 && static_cast<uint8_t>(bytes[2]) == 0xFF)
    return DecodeJpeg(bytes, max_texels);
  return absl::InvalidArgumentError("not a PNG or JPEG image");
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
      // A NaN or infinity on either side is a difference, unless both
      // hold the same infinity: std::max and `>` would pass NaN silently.
      const bool same_inf = std::isinf(x) && x == y;
      const double e = same_inf ? 0.0 : std::abs(x - y);
      if (!std::isfinite(e)) {
        ++d.non_finite;
        d.max_abs = std::numeric_limits<double>::infinity();
        differs = true;
        continue;
      }
      sum += e * e;
      d.max_abs = std::max(d.max_abs, e);
      differs = differs || e > threshold;
    }
    differing += differs;
  }
  const double n = std::max<size_t>(1, a.pixels.size());
  d.rmse = d.non_finite > 0 ? std::numeric_limits<double>::infinity() : std::sqrt(sum / (3 * n));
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
