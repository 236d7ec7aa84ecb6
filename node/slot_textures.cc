#include "node/slot_textures.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace treeray {

std::vector<uint32_t> SlotTextures::Used(const std::vector<Material>& materials,
                                         const std::vector<const ElementStore*>& stores) {
  std::vector<char> material_used(materials.size(), 0);
  for (const ElementStore* s : stores)
    if (s != nullptr)
      for (size_t i = 0; i < s->size(); ++i) {
        const MaterialId m = s->material(i);
        if (m < material_used.size()) material_used[m] = 1;
      }
  std::vector<uint32_t> used;
  for (size_t m = 0; m < materials.size(); ++m)
    if (material_used[m])
      for (uint32_t t : {materials[m].base_map, materials[m].emission_map})
        if (t != kNoTexture) used.push_back(t);
  std::sort(used.begin(), used.end());
  used.erase(std::unique(used.begin(), used.end()), used.end());
  return used;
}

void SlotTextures::Configure(uint64_t scene_version, uint32_t texture_count) {
  TextureSet dropped;  // freed after the lock is let go
  absl::MutexLock lock(&mu_);
  if (scene_version != scene_version_ || texture_count != held_.size()) {
    dropped = std::exchange(held_, TextureSet(texture_count));
    scene_version_ = scene_version;
  }
  used_.clear();
}

std::vector<uint32_t> SlotTextures::Settle(std::vector<uint32_t> used) {
  TextureSet dropped;
  std::vector<uint32_t> missing;
  absl::MutexLock lock(&mu_);
  for (uint32_t k = 0; k < held_.size(); ++k) {
    const bool use = std::binary_search(used.begin(), used.end(), k);
    if (!use && held_[k]) dropped.push_back(std::move(held_[k]));
    if (use && !held_[k]) missing.push_back(k);
  }
  used_ = std::move(used);
  return missing;
}

bool SlotTextures::Wanted(uint32_t id) const {
  absl::MutexLock lock(&mu_);
  return id < held_.size() && !held_[id] && std::binary_search(used_.begin(), used_.end(), id);
}

absl::Status SlotTextures::Put(uint32_t id, std::shared_ptr<const Texture> texture) {
  absl::MutexLock lock(&mu_);
  if (!(id < held_.size() && !held_[id] && std::binary_search(used_.begin(), used_.end(), id)))
    return absl::FailedPreconditionError(
        absl::StrCat("texture ", id, " is not one this slot's elements use and lack"));
  held_[id] = std::move(texture);
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const TextureSet>> SlotTextures::ForFrame(
    const std::vector<uint32_t>& used) const {
  auto set = std::make_shared<TextureSet>();
  absl::MutexLock lock(&mu_);
  set->resize(held_.size());
  for (uint32_t k : used) {
    if (k >= held_.size() || !held_[k])
      return absl::FailedPreconditionError(absl::StrCat(
          "texture ", k, " is used by this slot's elements and was not sent (NeedTextures)"));
    (*set)[k] = held_[k];
  }
  return set;
}

uint32_t SlotTextures::texture_count() const {
  absl::MutexLock lock(&mu_);
  return static_cast<uint32_t>(held_.size());
}

uint32_t SlotTextures::held() const {
  absl::MutexLock lock(&mu_);
  uint32_t n = 0;
  for (const auto& t : held_) n += t != nullptr;
  return n;
}

uint64_t SlotTextures::bytes() const {
  absl::MutexLock lock(&mu_);
  uint64_t n = 0;
  for (const auto& t : held_)
    if (t) n += t->bytes();
  return n;
}

}  // namespace treeray
