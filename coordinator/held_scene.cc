#include "coordinator/held_scene.h"

namespace treeray {

void HeldScene::Load(std::shared_ptr<const SceneSource> source, uint64_t fingerprint,
                     wire::SceneInfo info) {
  absl::MutexLock lock(&mu_);
  fingerprint_ = fingerprint;
  info_ = info;
  source_ = std::move(source);
  ++version_;
}

void HeldScene::Load(std::shared_ptr<const SceneSource> source) {
  absl::MutexLock lock(&mu_);
  fingerprint_ = 0;
  source_ = std::move(source);
  ++version_;
}

HeldScene::Snapshot HeldScene::Get() const {
  absl::MutexLock lock(&mu_);
  return {source_, version_};
}

uint64_t HeldScene::version() const {
  absl::MutexLock lock(&mu_);
  return version_;
}

std::optional<wire::SceneInfo> HeldScene::WithFingerprint(uint64_t fingerprint) const {
  absl::MutexLock lock(&mu_);
  if (!source_ || fingerprint_ == 0 || fingerprint_ != fingerprint) return std::nullopt;
  return info_;
}

void HeldScene::Commit(std::shared_ptr<const SceneSource> next, bool new_version) {
  absl::MutexLock lock(&mu_);
  fingerprint_ = 0;  // the held scene is no longer the uploaded bytes
  info_.set_elements(next->element_count());
  info_.set_degenerate_dropped(next->degenerate_dropped());
  source_ = std::move(next);
  if (new_version) ++version_;
}

}  // namespace treeray
