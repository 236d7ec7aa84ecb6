// An image texture a material samples (README, "Models"): 8-bit RGB texels
// as the file stores them, sRGB-encoded, with its sampler's wrap modes, and
// the one bilinear lookup every node runs at a textured hit.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "common/element.h"
#include "common/geometry.h"

namespace treeray {

// A texture no material map names.
inline constexpr uint32_t kNoTexture = 0xFFFFFFFFu;
// The most texels a texture may have (8192 x 8192): an image header that
// claims more is refused before its pixels are allocated.
inline constexpr uint64_t kMaxTextureTexels = uint64_t{1} << 26;
// The most bytes of texels a scene's textures may take together (the
// coordinator holds them all): a file of many large images is refused
// once it passes this, not when memory runs out.
inline constexpr uint64_t kMaxSceneTextureBytes = uint64_t{1} << 30;

// glTF's sampler wrap modes (OpenGL's values there).
enum class TextureWrap : uint8_t { kRepeat, kClampToEdge, kMirroredRepeat };

struct Texture {
  std::string name;  // for messages: "shelf.gltf#textures[0]"
  uint32_t width = 0;
  uint32_t height = 0;
  TextureWrap wrap_u = TextureWrap::kRepeat;
  TextureWrap wrap_v = TextureWrap::kRepeat;
  std::vector<uint8_t> texels;  // width x height x 3, top row first

  size_t bytes() const { return texels.size(); }
};

// The textures of a scene, or those a node holds (null: not held here).
using TextureSet = std::vector<std::shared_ptr<const Texture>>;

// Checks the size, the texel count and the wrap modes; the error names `where`.
absl::Status CheckTexture(const Texture& t, const std::string& where);

// The linear RGB of `t` at texture coordinate (u, v), (0, 0) being the
// top-left corner of the first texel: the four nearest texels, each
// decoded from sRGB, weighted bilinearly, with each axis wrapped by its
// mode. The same numbers on every node for the same (u, v).
Vec3 SampleTexture(const Texture& t, double u, double v);

// A map's affine change of texture coordinates (glTF's KHR_texture_transform):
// (u, v) -> (a u + b v + c, d u + e v + f), as m = {a, b, c, d, e, f}. It
// travels as these six doubles, so every node moves a coordinate to the
// same bits.
struct UvTransform {
  // The largest |number| a transform may hold, so that any finite texture
  // coordinate it moves stays finite (SampleTexture takes any finite one).
  static constexpr double kLimit = 0x1p32;

  std::array<double, 6> m = {1, 0, 0, 0, 1, 0};

  // The extension's matrix, translation x rotation x scale: offset (ou,
  // ov), rotation r in radians, scale (su, sv).
  static UvTransform FromOffsetRotationScale(double ou, double ov, double r, double su, double sv);
  bool identity() const { return m == UvTransform{}.m; }
  std::array<double, 2> Apply(const std::array<double, 2>& uv) const {
    return {m[0] * uv[0] + m[1] * uv[1] + m[2], m[3] * uv[0] + m[4] * uv[1] + m[5]};
  }
  bool operator==(const UvTransform&) const = default;
};

// The texture coordinate at a triangle hit with barycentric weights b1,
// b2 of corners 1 and 2.
inline std::array<double, 2> InterpolateUv(const std::array<TexCoord, 3>& uv, double b1,
                                           double b2) {
  const double b0 = 1 - b1 - b2;
  return {b0 * uv[0][0] + b1 * uv[1][0] + b2 * uv[2][0],
          b0 * uv[0][1] + b1 * uv[1][1] + b2 * uv[2][1]};
}

}  // namespace treeray
