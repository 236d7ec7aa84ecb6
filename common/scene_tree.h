// A scene spread over the interval tree, as the coordinator keeps it: the
// tree plus each element's current box and each object's elements, so
// that edits can be asked for by element id or by object name.
#pragma once

#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/interval_tree.h"
#include "common/scene.h"

namespace treeray {

class SceneTree {
 public:
  // Builds the tree for `scene` over `slots` slots; capacity 0 = default.
  SceneTree(const Scene& scene, Slot slots, uint64_t capacity);

  const IntervalTree& tree() const { return tree_; }
  size_t live_elements() const { return live_count_; }
  const Box* BoxOf(ElementId id) const;

  absl::Status RemoveElement(ElementId id);
  absl::Status InsertElement(ElementId id, const Box& box);
  absl::Status MoveElement(ElementId id, const Box& new_box);
  // Whole objects, by their scene name.
  absl::Status TranslateObject(const std::string& name, const Vec3& offset);
  absl::Status RemoveObject(const std::string& name);

  // M random edits (moves of elements and objects, removes and re-inserts),
  // seeded and repeatable. Returns the number of elements that changed slot.
  absl::StatusOr<uint64_t> RandomEdits(int count, uint32_t seed);

 private:
  absl::StatusOr<std::vector<ElementId>> ObjectElements(const std::string& name) const;

  IntervalTree tree_;
  Box scene_bounds_;
  // Element ids are dense (file order), so boxes are kept by index.
  std::vector<Box> boxes_;  // padded; valid where live_[id]
  std::vector<char> live_;  // 1 = in the tree; 0 = removed (box kept for re-insertion)
  size_t live_count_ = 0;
  absl::flat_hash_map<std::string, std::pair<ElementId, uint32_t>>
      objects_;  // name -> first, count
};

}  // namespace treeray
