// Slots in one process that hold copies of the same sets of one layout
// revision (the embedded renderer's slots, a test's) share one geometry
// over them instead of each building its own BVH: a copy is read-only and
// equal to its source, so one build serves them all. A daemon hosts one
// slot, so it builds its own. An entry lives while a slot holds it.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "node/slot_copies.h"
#include "node/slot_geometry.h"

namespace treeray {

class CopiesCache {
 public:
  using Build = std::function<absl::StatusOr<std::shared_ptr<const SlotGeometry>>()>;
  // The geometry held for (revision, sources), or what `build` makes. One
  // build at a time for a key: a slot that asks while another builds it
  // waits for that build (and builds itself if it failed).
  static absl::StatusOr<std::shared_ptr<const SlotGeometry>> GetOrBuild(
      uint64_t revision, const std::vector<SlotCopies::Source>& sources, const Build& build);
};

}  // namespace treeray
