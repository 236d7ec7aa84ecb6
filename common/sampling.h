// Deterministic sampling: every random number is a hash of where it is used
// (seed, pixel, sample, bounce path, purpose), never of order or timing, so
// any cluster layout draws the same samples.
#pragma once

#include <cstdint>
#include <glm/glm.hpp>

namespace treeray {

// A 64-bit mix of its inputs (splitmix64 finaliser chained).
uint64_t HashKey(uint64_t a, uint64_t b = 0, uint64_t c = 0, uint64_t d = 0, uint64_t e = 0);

// Uniform double in [0, 1) from a hash.
inline double UnitFromHash(uint64_t h) { return static_cast<double>(h >> 11) * 0x1.0p-53; }

// `count` stratified points in [0,1)^2: a jittered k x k grid when
// count = k^2; otherwise a jittered rank-1 lattice (one point per column,
// rows spread by the golden ratio). `key` scrambles the jitter. What all
// the points share (the grid's side, the lattice's rotation) is worked out
// once, for a light's many samples at one hit.
class StratifiedSet {
 public:
  StratifiedSet(uint32_t count, uint64_t key);
  // Point `index` (< count).
  glm::dvec2 At(uint32_t index) const;

 private:
  uint32_t count_;
  uint64_t key_;
  uint32_t k_;        // the grid's side, when k_ * k_ == count_
  double shift_ = 0;  // the lattice's rotation, otherwise
};

// Point `index` of StratifiedSet(count, key).
glm::dvec2 StratifiedSample(uint32_t index, uint32_t count, uint64_t key);

// The sub-pixel position of sample `index` of `spp` for pixel (i, j):
// (0.5, 0.5) when spp = 1.
glm::dvec2 PixelSampleOffset(uint32_t seed, uint32_t pixel, uint32_t index, uint32_t spp);

}  // namespace treeray
