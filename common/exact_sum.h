// An order-independent sum of RGB values: each addend is rounded once to a
// fixed point of 2^-60 and added as a 128-bit integer, so contributions
// that arrive in any order, from any cluster layout, give the same bits.
#pragma once

#include "absl/numeric/int128.h"
#include "common/geometry.h"

namespace treeray {

class ExactSum {
 public:
  void Add(const Vec3& v) {
    for (int c = 0; c < 3; ++c) sum_[c] += absl::int128(v[c] * kScale);
  }
  void Add(const ExactSum& o) {
    for (int c = 0; c < 3; ++c) sum_[c] += o.sum_[c];
  }
  // The integer sums, for sending a sum between processes exactly.
  absl::int128 raw(int c) const { return sum_[c]; }
  void AddRaw(int c, absl::int128 v) { sum_[c] += v; }
  bool IsZero() const { return sum_[0] == 0 && sum_[1] == 0 && sum_[2] == 0; }
  Vec3 Value() const {
    return {static_cast<double>(sum_[0]) / kScale, static_cast<double>(sum_[1]) / kScale,
            static_cast<double>(sum_[2]) / kScale};
  }

 private:
  static constexpr double kScale = 0x1p60;  // |values| up to 2^66, steps of 2^-60
  absl::int128 sum_[3] = {0, 0, 0};
};

}  // namespace treeray
