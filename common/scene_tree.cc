#include "common/scene_tree.h"

#include <random>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace treeray {

SceneTree::SceneTree(const Scene& scene, Slot slots, uint64_t capacity)
    : tree_(slots,
            capacity > 0 ? capacity : IntervalTree::DefaultCapacity(scene.elements.size(), slots)) {
  std::vector<TreeElement> elements;
  elements.reserve(scene.elements.size());
  boxes_.resize(scene.elements.size());
  live_.assign(scene.elements.size(), 1);
  live_count_ = scene.elements.size();
  for (ElementId id = 0; id < scene.elements.size(); ++id) {
    const Box b = PaddedBox(scene.elements.Bounds(id));
    elements.push_back({id, b});
    boxes_[id] = b;
    scene_bounds_.Extend(b);
  }
  for (const auto& [index, name] : scene.object_names)
    objects_[name] = {scene.objects[index].first, scene.objects[index].count};
  tree_.InsertAll(elements);
}

const Box* SceneTree::BoxOf(ElementId id) const {
  return id < live_.size() && live_[id] ? &boxes_[id] : nullptr;
}

absl::Status SceneTree::RemoveElement(ElementId id) {
  if (BoxOf(id) == nullptr)
    return absl::NotFoundError(absl::StrCat("element ", id, ": not in the scene"));
  TR_RETURN_IF_ERROR(tree_.Remove(id, boxes_[id]));
  live_[id] = 0;
  --live_count_;
  return absl::OkStatus();
}

absl::Status SceneTree::InsertElement(ElementId id, const Box& box) {
  if (BoxOf(id) != nullptr)
    return absl::AlreadyExistsError(absl::StrCat("element ", id, ": already in the scene"));
  const Box b = PaddedBox(box);
  TR_RETURN_IF_ERROR(tree_.Insert({id, b}));
  if (id >= boxes_.size()) {
    boxes_.resize(id + 1);
    live_.resize(id + 1, 0);
  }
  boxes_[id] = b;
  live_[id] = 1;
  ++live_count_;
  return absl::OkStatus();
}

absl::Status SceneTree::MoveElement(ElementId id, const Box& new_box) {
  if (BoxOf(id) == nullptr)
    return absl::NotFoundError(absl::StrCat("element ", id, ": not in the scene"));
  const Box b = PaddedBox(new_box);
  TR_RETURN_IF_ERROR(tree_.Move(id, boxes_[id], b));
  boxes_[id] = b;
  return absl::OkStatus();
}

absl::StatusOr<std::vector<ElementId>> SceneTree::ObjectElements(const std::string& name) const {
  auto it = objects_.find(name);
  if (it == objects_.end())
    return absl::NotFoundError(absl::StrCat("object '", name, "': no such name"));
  std::vector<ElementId> ids;
  for (uint32_t i = 0; i < it->second.second; ++i) ids.push_back(it->second.first + i);
  return ids;
}

absl::Status SceneTree::TranslateObject(const std::string& name, const Vec3& offset) {
  TR_ASSIGN_OR_RETURN(std::vector<ElementId> ids, ObjectElements(name));
  for (ElementId id : ids) {
    const Box* b = BoxOf(id);
    if (b == nullptr) continue;  // removed earlier
    TR_RETURN_IF_ERROR(MoveElement(id, Box{b->lo + offset, b->hi + offset}));
  }
  return absl::OkStatus();
}

absl::Status SceneTree::RemoveObject(const std::string& name) {
  TR_ASSIGN_OR_RETURN(std::vector<ElementId> ids, ObjectElements(name));
  for (ElementId id : ids)
    if (BoxOf(id) != nullptr) TR_RETURN_IF_ERROR(RemoveElement(id));
  return absl::OkStatus();
}

absl::StatusOr<uint64_t> SceneTree::RandomEdits(int count, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  const Vec3 extent = scene_bounds_.Empty() ? Vec3(1) : scene_bounds_.hi - scene_bounds_.lo;
  std::vector<ElementId> ids;
  ids.reserve(live_count_);
  for (ElementId id = 0; id < live_.size(); ++id)
    if (live_[id]) ids.push_back(id);
  std::vector<std::string> names;
  for (const auto& [name, range] : objects_)
    if (range.second <= 1000) names.push_back(name);
  std::sort(names.begin(), names.end());
  const uint64_t before = tree_.transfers();
  for (int i = 0; i < count && !ids.empty(); ++i) {
    const int kind = std::uniform_int_distribution<int>(0, 9)(rng);
    const ElementId id = ids[std::uniform_int_distribution<size_t>(0, ids.size() - 1)(rng)];
    if (kind < 6) {  // move an element by up to 5% of the scene's extent
      const Box* b = BoxOf(id);
      if (b == nullptr) continue;
      const Vec3 d = Vec3(u(rng), u(rng), u(rng)) * extent * 0.05;
      TR_RETURN_IF_ERROR(MoveElement(id, Box{b->lo + d, b->hi + d}));
    } else if (kind < 8) {  // remove, or put back a removed one
      if (live_[id]) {
        TR_RETURN_IF_ERROR(RemoveElement(id));
      } else {
        TR_RETURN_IF_ERROR(InsertElement(id, boxes_[id]));
      }
    } else if (!names.empty()) {  // move a whole object
      const std::string& name =
          names[std::uniform_int_distribution<size_t>(0, names.size() - 1)(rng)];
      TR_RETURN_IF_ERROR(TranslateObject(name, Vec3(u(rng), u(rng), u(rng)) * extent * 0.02));
    }
  }
  return tree_.transfers() - before;
}

}  // namespace treeray
