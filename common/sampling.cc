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

StratifiedSet::StratifiedSet(uint32_t count, uint64_t key)
    : count_(count),
      key_(key),
      k_(static_cast<uint32_t>(std::lround(std::sqrt(static_cast<double>(count))))) {
  // Any count but a square: the lattice is rotated per key.
  if (k_ * k_ != count_) shift_ = UnitFromHash(HashKey(key_, 0x524f54ULL));
}

glm::dvec2 StratifiedSet::At(uint32_t index) const {
  const uint64_t h = HashKey(key_, index);
  const double jx = UnitFromHash(h);
  const double jy = UnitFromHash(Mix(h));
  if (k_ * k_ == count_) {  // jittered k x k grid: one point per cell
    return {(index % k_ + jx) / k_, (index / k_ + jy) / k_};
  }
  // A jittered rank-1 (Fibonacci-like) lattice, one point per column, rows
  // spread by the golden ratio.
  constexpr double kGolden = 0.6180339887498949;
  double y = index * kGolden + shift_ + (jy - 0.5) / count_;
  y -= std::floor(y);
  return {(index + jx) / count_, y};
}

glm::dvec2 StratifiedSample(uint32_t index, uint32_t count, uint64_t key) {
  return StratifiedSet(count, key).At(index);
}

glm::dvec2 PixelSampleOffset(uint32_t seed, uint32_t pixel, uint32_t index, uint32_t spp) {
  if (spp == 1) return {0.5, 0.5};
  return StratifiedSample(index, spp, HashKey(seed, pixel, 0x5049584cULL));
}

}  // namespace treeray
