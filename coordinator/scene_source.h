// What the coordinator holds of a loaded scene, and how it reads the
// scene's elements again to place them: from memory (a scene the embedded
// renderer parsed, which its slots share) or from an upload's files kept
// on disk and parsed again as a stream, so that the coordinator never
// holds a remote scene's elements. Either gives them camera-relative. A
// scene with its file can be edited (Edit): what changes is worked out
// from the objects the edit names alone (coordinator/scene_document.h).
#pragma once

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "cluster/id_range.h"
#include "common/placement_plan.h"
#include "common/scene.h"
#include "common/scene_loader.h"
#include "coordinator/scene_document.h"

namespace treeray {

class SceneSource;

// What an edit file does to a loaded scene: the scene after it, and the
// element changes the tree is to make, camera-relative in the frame of
// the scene as it was loaded.
struct SceneEdit {
  std::shared_ptr<const SceneSource> next;
  std::vector<std::pair<ElementId, Box>> removals;     // ids before; padded boxes
  std::vector<std::pair<ElementId, Element>> inserts;  // ids after
  std::vector<IdRange> renumber;                       // empty: kept ids stay
  // Elements of moved objects that keep their count: changed in place.
  struct Move {
    ElementId from;  // id before
    Box box;         // padded box before
    ElementId to;    // id after
    Element element;
  };
  std::vector<Move> moves;
  bool lights_changed = false;
  bool camera_changed = false;
  int operations = 0;
  int objects_changed = 0;
};

class SceneSource : public std::enable_shared_from_this<SceneSource> {
 public:
  // A parsed scene, its elements held; without its file it cannot be edited.
  // Positions are made relative to `origin`, by default the camera's
  // (an edited scene keeps the frame it was loaded in: a test renders a
  // fresh one in that frame to compare bit for bit).
  static std::shared_ptr<const SceneSource> FromScene(Scene scene,
                                                      std::optional<Vec3> origin = std::nullopt);
  // The same with the file it was parsed from (which must stay as it is),
  // its meshes where `resolve` says: it can be edited.
  static std::shared_ptr<const SceneSource> FromSceneFile(Scene scene, std::string json_path,
                                                          MeshResolver resolve);
  // Validates the uploaded scene at `json_path`, its meshes where `files`
  // says (by their "file" strings), keeping none of its elements; every
  // error names the JSON path or the file and face. Owns `dir` and
  // removes it at the end (with every scene edited from this one).
  static absl::StatusOr<std::shared_ptr<const SceneSource>> FromUpload(
      std::filesystem::path dir, std::string json_path, std::map<std::string, std::string> files);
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
  // A sample of the elements' padded boxes, camera-relative, that
  // placement chooses its boundaries from: taken as an upload is
  // validated, else (a held or an edited scene) by reading the elements
  // once, when first asked.
  absl::StatusOr<std::shared_ptr<const BoxSample>> Sample() const;

  // Applies the edit file (common/scene_edits.h): all or nothing, errors
  // naming the operation and field. Mesh files that inserted objects name
  // are read where `new_files` says (by their "file" strings), unless the
  // scene already has a file of that name.
  absl::StatusOr<SceneEdit> Edit(const std::string& edits_json,
                                 const std::map<std::string, std::string>& new_files) const;
  // A folder for what edits bring (mesh files, the edited scene file),
  // made on first use, removed with the last scene that shares it.
  absl::StatusOr<std::filesystem::path> WorkDir() const;

 private:
  struct Folder;
  SceneSource() = default;
  absl::StatusOr<std::shared_ptr<const SceneDocument>> Document() const;
  // The scene file as it now is: the loaded one, or an edited one
  // written when first needed.
  absl::StatusOr<std::string> JsonPath() const;
  absl::StatusOr<std::string> Resolve(const std::string& file) const;
  // Edit's work; Edit puts its errors in the sender's names.
  // What an edited scene takes over from this one: editable, its mesh
  // resolver, its frame and its folder.
  void InheritInto(SceneSource& next) const;
  absl::StatusOr<SceneEdit> EditIn(const std::string& edits_json,
                                   const std::map<std::string, std::string>& new_files) const;

  Scene scene_;
  bool held_ = false;
  bool editable_ = false;
  std::string json_path_;                     // empty for an edited scene until written
  MeshResolver resolve_;                      // meshes not among files_
  std::map<std::string, std::string> files_;  // "file" string -> path here
  Vec3 origin_{0};                            // what Recenter subtracted
  uint64_t elements_ = 0, degenerate_dropped_ = 0;
  double ray_reach_ = 0;
  Box bounds_;  // world; for an edited scene, a hull over its history
  // Elements per object, in file order (object ids are contiguous).
  std::shared_ptr<const std::vector<uint32_t>> counts_;
  std::shared_ptr<const std::vector<uint64_t>> first_;  // per object its first id; the total last
  mutable absl::Mutex mu_;
  mutable std::shared_ptr<Folder> folder_ ABSL_GUARDED_BY(mu_);
  mutable std::shared_ptr<const SceneDocument> document_ ABSL_GUARDED_BY(mu_);
  mutable std::string written_ ABSL_GUARDED_BY(mu_);
  mutable std::shared_ptr<const BoxSample> sample_
      ABSL_GUARDED_BY(mu_);  // an edited scene's file, once written
};

}  // namespace treeray
