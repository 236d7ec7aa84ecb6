// The scene the coordinator holds (kept, so that a node that restarts is
// refilled), its version (what the nodes must hold to trace it) and, for
// an upload, a fingerprint of the bytes it came from. Thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>

#include "absl/synchronization/mutex.h"
#include "coordinator/scene_source.h"
#include "proto/cluster.pb.h"

namespace treeray {

class HeldScene {
 public:
  struct Snapshot {
    std::shared_ptr<const SceneSource> source;  // null: none loaded
    uint64_t version = 0;
  };
  // An uploaded scene, with the fingerprint of its bytes.
  void Load(std::shared_ptr<const SceneSource> source, uint64_t fingerprint, wire::SceneInfo info);
  // A scene from this process (no fingerprint).
  void Load(std::shared_ptr<const SceneSource> source);
  Snapshot Get() const;
  uint64_t version() const;
  // What is held, when it came from exactly these bytes.
  std::optional<wire::SceneInfo> WithFingerprint(uint64_t fingerprint) const;
  // An edit's result is the held scene from now on; `new_version`: the
  // nodes' tree is stale and placed again, whole, at the next frame.
  void Commit(std::shared_ptr<const SceneSource> next, bool new_version);

 private:
  mutable absl::Mutex mu_;
  std::shared_ptr<const SceneSource> source_ ABSL_GUARDED_BY(mu_);
  uint64_t version_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t fingerprint_ ABSL_GUARDED_BY(mu_) = 0;  // 0 = not from an upload
  wire::SceneInfo info_ ABSL_GUARDED_BY(mu_);
};

}  // namespace treeray
