// The textures one slot holds: those the maps of its elements' materials
// name (of its share and of the copies it holds), sent by the coordinator
// before a frame (NeedTextures, PutTextures), and no others. A texture a
// slot's elements do not use never reaches it, and one they stop using
// is dropped. Thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/element_store.h"
#include "common/scene.h"

namespace treeray {

class SlotTextures {
 public:
  // The textures the maps of `materials` name over the elements of
  // `stores` (null ones skipped), ascending.
  static std::vector<uint32_t> Used(const std::vector<Material>& materials,
                                    const std::vector<const ElementStore*>& stores);

  // A new configuration. Textures of the same scene version are kept
  // (a tree placed again holds the same scene); others are dropped.
  void Configure(uint64_t scene_version, uint32_t texture_count);
  // The slot's elements now use `used` (ascending): what is held and not
  // used is dropped; the ids of `used` not held are returned.
  std::vector<uint32_t> Settle(std::vector<uint32_t> used);
  // Whether texture `id` is one the slot uses and lacks (the only kind
  // Put takes).
  bool Wanted(uint32_t id) const;
  // Texture `id`; FAILED_PRECONDITION unless Wanted(id).
  absl::Status Put(uint32_t id, std::shared_ptr<const Texture> texture);
  // Every texture of `used` (ascending) held: the set a frame shades
  // with (null where not used); else FAILED_PRECONDITION naming the first
  // missing one.
  absl::StatusOr<std::shared_ptr<const TextureSet>> ForFrame(
      const std::vector<uint32_t>& used) const;

  uint32_t texture_count() const;
  uint32_t held() const;
  uint64_t bytes() const;

 private:
  mutable absl::Mutex mu_;
  uint64_t scene_version_ ABSL_GUARDED_BY(mu_) = 0;
  TextureSet held_ ABSL_GUARDED_BY(mu_);             // index = texture id; null: not held
  std::vector<uint32_t> used_ ABSL_GUARDED_BY(mu_);  // as Settle last heard
};

}  // namespace treeray
