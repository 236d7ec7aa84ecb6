// What the coordinator holds of a loaded scene, and how it reads the
// scene's elements again to place them: from memory (a scene the embedded
// renderer parsed, which its slots share) or from an upload's files kept
// on disk and parsed again as a stream, so that the coordinator never
// holds a remote scene's elements. Either gives them camera-relative.
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/scene.h"
#include "common/scene_loader.h"

namespace treeray {

class SceneSource : public std::enable_shared_from_this<SceneSource> {
 public:
  // A parsed scene, its elements held.
  static std::shared_ptr<const SceneSource> FromScene(Scene scene);
  // Validates the uploaded scene at `json_path`, its meshes where
  // `resolve` says, keeping none of its elements; every error names the
  // JSON path or the file and face. Owns `dir` and removes it at the end.
  static absl::StatusOr<std::shared_ptr<const SceneSource>> FromUpload(std::filesystem::path dir,
                                                                       std::string json_path, MeshResolver resolve);
  ~SceneSource();
  SceneSource(const SceneSource&) = delete;
  SceneSource& operator=(const SceneSource&) = delete;

  // Camera-relative; its elements are held only for a scene from memory.
  const Scene& scene() const { return scene_; }
  uint64_t element_count() const { return elements_; }
  uint64_t degenerate_dropped() const { return degenerate_dropped_; }
  double ray_reach() const { return ray_reach_; }
  // The held elements (for a one-slot placement in this process), or null.
  std::shared_ptr<const ElementStore> store() const;

  // Gives every element in id order, camera-relative, until `add` fails.
  using ElementFn = std::function<absl::Status(ElementId, const Element&)>;
  absl::Status ForEachElement(const ElementFn& add) const;

 private:
  SceneSource() = default;
  Scene scene_;
  bool held_ = false;
  std::filesystem::path dir_;                 // an upload's folder, removed with this
  std::string json_path_;
  MeshResolver resolve_;
  Vec3 origin_{0};  // what Recenter subtracted
  uint64_t elements_ = 0, degenerate_dropped_ = 0;
  double ray_reach_ = 0;
};

}  // namespace treeray
