// An order-independent sum of RGB values: each addend is rounded once to a
// fixed point of 2^-60 and added as a 128-bit integer, so contributions
// that arrive in any order, from any cluster layout, give the same bits.
#pragma once

#include <cmath>
#include <limits>

#include "absl/numeric/int128.h"
#include "common/geometry.h"

namespace treeray {

class ExactSum {
 public:
  // Whether `v` can be summed exactly: finite, each |component| below 2^66
  // (beyond it the fixed point leaves the 128-bit range).
  static bool Summable(const Vec3& v) {
    for (int c = 0; c < 3; ++c)
      if (!(std::abs(v[c]) < kLimit)) return false;  // NaN fails too
    return true;
  }
  // An addend that is not Summable makes the sum invalid: its Value() is
  // NaN from then on, so that it fails where it is checked (Film) rather
  // than being dropped.
  void Add(const Vec3& v) {
    if (!Summable(v)) {
      invalid_ = true;
      return;
    }
    for (int c = 0; c < 3; ++c) {
      // Both conversions truncate towards zero; below 2^63 (values below
      // 8, nearly every contribution) the 64-bit one is a single
      // instruction instead of a library call.
      const double x = v[c] * kScale;
      sum_[c] += std::abs(x) < 0x1p63 ? absl::int128(static_cast<int64_t>(x)) : absl::int128(x);
    }
  }
  void Add(const ExactSum& o) {
    for (int c = 0; c < 3; ++c) sum_[c] += o.sum_[c];
    invalid_ |= o.invalid_;
  }
  // The integer sums, for sending a sum between processes exactly.
  absl::int128 raw(int c) const { return sum_[c]; }
  void AddRaw(int c, absl::int128 v) { sum_[c] += v; }
  bool IsZero() const { return sum_[0] == 0 && sum_[1] == 0 && sum_[2] == 0; }
  Vec3 Value() const {
    if (invalid_) return Vec3(std::numeric_limits<double>::quiet_NaN());
    return {static_cast<double>(sum_[0]) / kScale, static_cast<double>(sum_[1]) / kScale,
            static_cast<double>(sum_[2]) / kScale};
  }

 private:
  static constexpr double kScale = 0x1p60;  // |values| up to 2^66, steps of 2^-60
  static constexpr double kLimit = 0x1p66;
  absl::int128 sum_[3] = {0, 0, 0};
  bool invalid_ = false;
};

}  // namespace treeray
