#include "common/sampling.h"

#include <cmath>

namespace treeray {
namespace {

uint64_t Mix(uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

}  // namespace

uint64_t HashKey(uint64_t a, uint64_t b, uint64_t c, uint64_t d, uint64_t e) {
  uint64_t h = Mix(a);
  h = Mix(h ^ b);
  h = Mix(h ^ c);
  h = Mix(h ^ d);
  return Mix(h ^ e);
}

glm::dvec2 StratifiedSample(uint32_t index, uint32_t count, uint64_t key) {
  const uint32_t cols = static_cast<uint32_t>(std::ceil(std::sqrt(static_cast<double>(count))));
  const uint32_t rows = (count + cols - 1) / cols;
  const uint32_t row = index / cols;
  // The last row may be short: its cells are widened to fill [0,1).
  const uint32_t in_row = (row + 1 == rows) ? count - row * cols : cols;
  const uint32_t col = index % cols;
  const uint64_t h = HashKey(key, index);
  const double jx = UnitFromHash(h);
  const double jy = UnitFromHash(Mix(h));
  return {(col + jx) / in_row, (row + jy) / rows};
}

glm::dvec2 PixelSampleOffset(uint32_t seed, uint32_t pixel, uint32_t index,
                             uint32_t spp) {
  if (spp == 1) return {0.5, 0.5};
  return StratifiedSample(index, spp, HashKey(seed, pixel, 0x5049584cULL));
}

}  // namespace treeray
