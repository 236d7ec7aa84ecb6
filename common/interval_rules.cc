#include "common/interval_rules.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"

namespace treeray {

std::string Interval::ToString() const {
  if (Empty()) return "[empty]";
  return absl::StrFormat("[%.9g, %.9g]", lo, hi);
}

double PadAmount(double x) {
  // 2^-40 of the magnitude: far below any modelling precision, far above
  // double rounding; the floor keeps x = 0 a true interval.
  return std::max(std::abs(x), std::numeric_limits<double>::min() * 0x1p40) * 0x1p-40;
}

Box PaddedBox(const Box& b) {
  Box p = b;
  for (int a = 0; a < 3; ++a) {
    if (!(p.hi[a] > p.lo[a])) {
      const double m = 0.5 * (p.lo[a] + p.hi[a]);
      p.lo[a] = m - PadAmount(m);
      p.hi[a] = m + PadAmount(m);
    }
  }
  return p;
}

std::string RuleViolation(const Interval& c, const Interval& l, const Interval& r) {
  if (!l.Empty() && !r.Empty() && !(l.hi < r.lo))
    return absl::StrFormat("L.hi < R.lo fails (L %s, R %s)", l.ToString(), r.ToString());
  if (!c.Empty() && !r.Empty() && !(c.lo < r.lo))
    return absl::StrFormat("C.lo < R.lo fails (C %s, R %s)", c.ToString(), r.ToString());
  if (!c.Empty() && !l.Empty() && !(c.hi > l.hi))
    return absl::StrFormat("C.hi > L.hi fails (C %s, L %s)", c.ToString(), l.ToString());
  return "";
}

}  // namespace treeray
