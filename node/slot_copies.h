// Read-only copies of ancestors' element sets that one slot holds, so that
// a ray at this slot tests them here instead of hopping up the tree: the
// upper slots' sets span the scene, and without copies every ray visits
// them. A copy is a cache: placement and edits stay the authority, the
// copies are of one layout revision, and a frame of another revision
// tests none (node/slot_copier.h sends them; node/ray_protocol.cc tests
// them).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/strings/string_view.h"
#include "common/element_store.h"
#include "common/tree_slots.h"
#include "node/slot_geometry.h"

namespace treeray {

// A set's fingerprint is the sum (mod 2^64) of its elements' record
// fingerprints, so that it needs no order: a copy equals its source when
// their counts and fingerprints agree.
uint64_t RecordFingerprint(ElementId id, absl::string_view record);
uint64_t StoreFingerprint(const ElementStore& store);

class SlotCopies {
 public:
  struct Source {
    Slot slot = 0;  // the ancestor whose set this is
    uint64_t elements = 0;
    uint64_t fingerprint = 0;
  };
  SlotCopies(uint64_t revision, Slot slot_count, std::vector<Source> sources,
             std::shared_ptr<const SlotGeometry> geometry);

  uint64_t revision() const { return revision_; }
  // Whether slot k's whole set is held here.
  bool covers(Slot k) const { return k < covered_.size() && covered_[k]; }
  // Whether every slot's set is held here: the whole scene.
  bool covers_all() const { return covers_all_; }
  const SlotGeometry& geometry() const { return *geometry_; }
  const std::vector<Source>& sources() const { return sources_; }

 private:
  const uint64_t revision_;
  std::vector<bool> covered_;  // index = slot
  bool covers_all_ = false;
  std::vector<Source> sources_;
  std::shared_ptr<const SlotGeometry> geometry_;
};

}  // namespace treeray
