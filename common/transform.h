// 4x4 affine transforms as the scene format writes them (row-major, applied
// to column vectors), and their products, for the edit files' and the
// animations' transforms. In double: a transform composed here must round
// as every reader of the same matrices does.
#pragma once

#include <array>

namespace treeray {

using Mat = std::array<double, 16>;  // row-major 4x4, applied to column vectors

inline Mat IdentityMat() { return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; }

inline Mat TranslationMat(double x, double y, double z) {
  return {1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1};
}

// a b: b applied first.
inline Mat Multiply(const Mat& a, const Mat& b) {
  Mat c{};
  for (int r = 0; r < 4; ++r)
    for (int k = 0; k < 4; ++k) {
      double s = 0;
      for (int i = 0; i < 4; ++i) s += a[4 * r + i] * b[4 * i + k];
      c[4 * r + k] = s;
    }
  return c;
}

}  // namespace treeray
