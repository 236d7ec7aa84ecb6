// What a slot's share costs in memory, per element: the model placement
// checks a node's --memory against, at every slot and at the coordinator.
#pragma once

#include <cstdint>

namespace treeray {

// What a slot holds per element, measured on the 16.8M-triangle
// displaced mesh over 15 daemons (tests/bench/run_scale_daemons.sh): while
// elements pass through it (their records, boxes and sort orders), and
// once it keeps them (its store, interval state and Embree BVH).
inline constexpr uint64_t kPassingBytesPerElement = 200;
inline constexpr uint64_t kKeptBytesPerElement = 320;

}  // namespace treeray
