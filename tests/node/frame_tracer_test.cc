#include "node/frame_tracer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

namespace treeray {
namespace {

// Every run is issued by exactly one slot, in proportion to the shares,
// and each slot's runs spread over the whole frame.
TEST(DealtRuns, EveryRunGoesToOneSlotInProportionToItsShare) {
  const std::vector<double> shares = {0.5, 0.3, 0.2, 0.0};
  constexpr uint64_t kRuns = 4000;
  std::vector<int> owners(kRuns, 0);
  for (Slot k = 1; k <= shares.size(); ++k) {
    const std::vector<uint64_t> own = DealtRuns(shares, k, kRuns);
    EXPECT_TRUE(std::is_sorted(own.begin(), own.end()));
    EXPECT_NEAR(static_cast<double>(own.size()), shares[k - 1] * kRuns, 0.01 * kRuns)
        << "slot " << k;
    for (uint64_t g : own) ++owners[g];
    if (own.empty()) continue;
    // No long stretch of the frame without this slot's runs.
    uint64_t gap = own.front();
    for (size_t i = 1; i < own.size(); ++i) gap = std::max(gap, own[i] - own[i - 1]);
    EXPECT_LE(gap, 8u) << "slot " << k;
  }
  EXPECT_TRUE(std::all_of(owners.begin(), owners.end(), [](int n) { return n == 1; }));
  EXPECT_TRUE(DealtRuns(shares, 4, kRuns).empty());  // a share of 0 issues nothing
}

}  // namespace
}  // namespace treeray
