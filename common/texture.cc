#include "common/texture.h"

#include <array>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/optics.h"

namespace treeray {
namespace {

// sRGB byte -> linear value, once per process: the same table everywhere.
const std::array<double, 256>& SrgbTable() {
  static const std::array<double, 256> table = [] {
    std::array<double, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = SrgbToLinear(i / 255.0);
    return t;
  }();
  return table;
}

// `c` reduced to one period of its wrap, so that the texel index below
// stays small for any finite coordinate. Each step is exact in double for
// |c| < 2^52: floor, halving and doubling, and a difference of nearby values.
double Reduce(double c, TextureWrap wrap) {
  switch (wrap) {
    case TextureWrap::kRepeat:
      return c - std::floor(c);  // [0, 1)
    case TextureWrap::kMirroredRepeat:
      return c - 2 * std::floor(c / 2);  // [0, 2)
    case TextureWrap::kClampToEdge:
      return std::clamp(c, 0.0, 1.0);  // beyond, the edge texel repeats anyway
  }
  return c;
}

// Texel index `i` of an axis of `n` texels, wrapped.
int64_t Wrap(int64_t i, int64_t n, TextureWrap wrap) {
  switch (wrap) {
    case TextureWrap::kRepeat:
      return ((i % n) + n) % n;
    case TextureWrap::kMirroredRepeat: {
      const int64_t k = ((i % (2 * n)) + 2 * n) % (2 * n);
      return k < n ? k : 2 * n - 1 - k;
    }
    case TextureWrap::kClampToEdge:
      return std::clamp<int64_t>(i, 0, n - 1);
  }
  return 0;
}

}  // namespace

absl::Status CheckTexture(const Texture& t, const std::string& where) {
  if (t.width < 1 || t.height < 1 || static_cast<uint64_t>(t.width) * t.height > kMaxTextureTexels)
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", t.width, " x ", t.height,
                                                   " texels; 1 to ", kMaxTextureTexels,
                                                   " are allowed"));
  if (t.texels.size() != static_cast<size_t>(t.width) * t.height * 3)
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", t.texels.size(),
                                                   " bytes of texels; RGB needs ",
                                                   static_cast<uint64_t>(t.width) * t.height * 3));
  for (TextureWrap w : {t.wrap_u, t.wrap_v})
    if (w > TextureWrap::kMirroredRepeat)
      return absl::InvalidArgumentError(absl::StrCat(where, ": unknown wrap mode"));
  return absl::OkStatus();
}

Vec3 SampleTexture(const Texture& t, double u, double v) {
  const std::array<double, 256>& lin = SrgbTable();
  const double x = Reduce(u, t.wrap_u) * t.width - 0.5;
  const double y = Reduce(v, t.wrap_v) * t.height - 0.5;
  const double x0 = std::floor(x), y0 = std::floor(y);
  const double fx = x - x0, fy = y - y0;
  const int64_t w = t.width, h = t.height;
  const int64_t xs[2] = {Wrap(static_cast<int64_t>(x0), w, t.wrap_u),
                         Wrap(static_cast<int64_t>(x0) + 1, w, t.wrap_u)};
  const int64_t ys[2] = {Wrap(static_cast<int64_t>(y0), h, t.wrap_v),
                         Wrap(static_cast<int64_t>(y0) + 1, h, t.wrap_v)};
  const double wx[2] = {1 - fx, fx}, wy[2] = {1 - fy, fy};
  Vec3 sum(0);
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 2; ++i) {
      const uint8_t* p = &t.texels[static_cast<size_t>(3 * (ys[j] * w + xs[i]))];
      sum += (wy[j] * wx[i]) * Vec3(lin[p[0]], lin[p[1]], lin[p[2]]);
    }
  return sum;
}

UvTransform UvTransform::FromOffsetRotationScale(double ou, double ov, double r, double su,
                                                 double sv) {
  // Rotation x scale is [cos su, sin sv; -sin su, cos sv]: the rotation
  // as the extension's GLSL lists its numbers, read by rows. (Read as GLSL
  // does, by columns, it turns the other way, and the Khronos sample
  // TextureTransformTest.gltf shows its red "opposite direction" marker.)
  const double c = std::cos(r), s = std::sin(r);
  return UvTransform{{c * su, s * sv, ou, -s * su, c * sv, ov}};
}

}  // namespace treeray
