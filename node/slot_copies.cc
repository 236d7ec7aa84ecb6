#include "node/slot_copies.h"

#include "cluster/scene_wire.h"

namespace treeray {

uint64_t RecordFingerprint(ElementId id, absl::string_view record) {
  // FNV-1a over the id and the record's bytes, then a final mix: stable
  // across processes and builds, unlike a seeded hash.
  uint64_t h = 1469598103934665603ull;
  auto byte = [&h](uint8_t b) {
    h ^= b;
    h *= 1099511628211ull;
  };
  for (int i = 0; i < 4; ++i) byte(static_cast<uint8_t>(id >> (8 * i)));
  for (char c : record) byte(static_cast<uint8_t>(c));
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdull;
  h ^= h >> 33;
  return h;
}

uint64_t StoreFingerprint(const ElementStore& store) {
  uint64_t sum = 0;
  ElementBatchWriter w;
  for (size_t i = 0; i < store.size(); ++i) {
    w.Add(store.id(i), store.Get(i));
    const wire::ElementBatch one = w.Take();
    sum += RecordFingerprint(store.id(i), one.records());
  }
  return sum;
}

SlotCopies::SlotCopies(uint64_t revision, Slot slot_count, std::vector<Source> sources,
                       std::shared_ptr<const SlotGeometry> geometry)
    : revision_(revision),
      covered_(slot_count + 1, false),
      sources_(std::move(sources)),
      geometry_(std::move(geometry)) {
  for (const Source& s : sources_)
    if (s.slot < covered_.size()) covered_[s.slot] = true;
  covers_all_ = true;
  for (Slot k = 1; k <= slot_count; ++k) covers_all_ = covers_all_ && covered_[k];
}

}  // namespace treeray
