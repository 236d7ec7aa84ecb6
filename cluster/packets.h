// What travels between slots while a frame is traced (DESIGN.md, "The ray
// protocol"): a ray with its search state and the route still to come, a
// return packet with a finished ray's total, and a pixel's contribution.
// The wire codec (cluster/ray_wire.h) and the slots' protocol
// (node/ray_protocol.h) both speak these.
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/geometry.h"
#include "common/ray.h"
#include "common/scene.h"
#include "common/tree_slots.h"

namespace treeray {

enum class RecursionMode { kAccumulate, kReturn };
const char* RecursionModeName(RecursionMode m);
absl::StatusOr<RecursionMode> ParseRecursionMode(const std::string& s);

// A ray's stops still to come, the next one last. It is computed once,
// where the ray starts, and travels with it (1 byte a stop), so no later
// stop searches the tree again: each only checks that its next stop's box
// still meets the ray's interval, which its best hit may have shortened.
// Held inline up to kInline stops (no allocation per ray), beyond on the heap.
class Route {
 public:
  static constexpr size_t kInline = 14;
  Route() = default;
  Route(std::initializer_list<uint16_t> stops) {
    for (uint16_t k : stops) push_back(k);
  }
  bool empty() const { return size_ == 0; }
  size_t size() const { return size_; }
  void clear() {
    size_ = 0;
    spill_.clear();
  }
  void push_back(uint16_t k) {
    if (size_ < kInline && spill_.empty()) {
      inline_[size_++] = k;
      return;
    }
    if (spill_.empty()) spill_.assign(inline_.begin(), inline_.begin() + size_);
    spill_.push_back(k);
    ++size_;
  }
  uint16_t back() const { return spill_.empty() ? inline_[size_ - 1] : spill_.back(); }
  void pop_back() {
    --size_;
    if (!spill_.empty()) spill_.pop_back();
  }
  void assign(size_t n, uint16_t k) {
    clear();
    for (size_t i = 0; i < n; ++i) push_back(k);
  }
  uint16_t operator[](size_t i) const { return spill_.empty() ? inline_[i] : spill_[i]; }
  bool operator==(const Route& o) const {
    if (size_ != o.size_) return false;
    for (size_t i = 0; i < size_; ++i)
      if ((*this)[i] != o[i]) return false;
    return true;
  }

 private:
  uint32_t size_ = 0;
  std::array<uint16_t, kInline> inline_{};
  std::vector<uint16_t> spill_;  // all the stops, once more than kInline
};

// Where a return packet goes: the slot and the waiting ray there. Slot 0
// is the pixel collector (the camera's node in the cluster).
struct ReturnAddress {
  Slot slot = 0;
  uint64_t wait_id = 0;
};

// A ray in flight between slots, with its search state.
struct RayPacket {
  enum class Phase : uint8_t { kSearch, kShade };
  RayWork ray;
  Phase phase = Phase::kSearch;
  // Best hit so far on the route.
  double t_best = kInfinity;
  ElementId best = kNoElement;
  Slot best_slot = 0;
  // Not on the wire: where best_slot's store holds `best`, as the
  // intersector found it (Hit::entry); shading checks it before use.
  uint32_t best_entry = 0xFFFFFFFFu;
  Route route;        // the stops still to come (search phase)
  ReturnAddress ret;  // return mode
};

// A return packet (return mode): factor ⊙ L of a finished ray.
struct ReturnPacket {
  ReturnAddress to;
  Vec3 value{0};
  uint32_t pixel = 0;
};

// A contribution to a pixel (accumulate mode, and finished primaries in
// return mode).
struct PixelContribution {
  uint32_t pixel = 0;
  Vec3 value{0};
};

}  // namespace treeray
