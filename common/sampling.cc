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
  const uint32_t k = static_cast<uint32_t>(std::lround(std::sqrt(static_cast<double>(count))));
  const uint64_t h = HashKey(key, index);
  const double jx = UnitFromHash(h);
  const double jy = UnitFromHash(Mix(h));
  if (k * k == count) {  // jittered k x k grid: one point per cell
    return {(index % k + jx) / k, (index / k + jy) / k};
  }
  // Any other count: a jittered rank-1 (Fibonacci-like) lattice, one point
  // per column, rows spread by the golden ratio, rotated per key.
  constexpr double kGolden = 0.6180339887498949;
  const double shift = UnitFromHash(HashKey(key, 0x524f54ULL));
  double y = index * kGolden + shift + (jy - 0.5) / count;
  y -= std::floor(y);
  return {(index + jx) / count, y};
}

glm::dvec2 PixelSampleOffset(uint32_t seed, uint32_t pixel, uint32_t index, uint32_t spp) {
  if (spp == 1) return {0.5, 0.5};
  return StratifiedSample(index, spp, HashKey(seed, pixel, 0x5049584cULL));
}

}  // namespace treeray
