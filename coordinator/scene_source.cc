#include "coordinator/scene_source.h"

#include <fstream>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "common/status_macros.h"

namespace treeray {
namespace {

// Counts a streamed scene's elements and bounds them in world space.
class BoundsSink final : public ElementSink {
 public:
  absl::Status Add(const Element& e) override {
    bounds.Extend(e.Bounds());
    return absl::OkStatus();
  }
  Box bounds;
};

// Translates each element of the stream and hands it on, numbered.
class TranslatingSink final : public ElementSink {
 public:
  TranslatingSink(Vec3 offset, const SceneSource::ElementFn& add) : offset_(offset), add_(add) {}
  absl::Status Add(const Element& e) override {
    Element moved = e;
    moved.Translate(offset_);
    return add_(next_++, moved);
  }
  ElementId next() const { return next_; }

 private:
  const Vec3 offset_;
  const SceneSource::ElementFn& add_;
  ElementId next_ = 0;
};

}  // namespace

std::shared_ptr<const SceneSource> SceneSource::FromScene(Scene scene) {
  std::shared_ptr<SceneSource> s(new SceneSource());
  const Box world = scene.Bounds();
  s->origin_ = scene.camera.position;
  s->ray_reach_ = RayReach(world, s->origin_);
  s->elements_ = scene.elements.size();
  s->degenerate_dropped_ = scene.DegenerateDropped();
  // Geometry far from the world origin keeps its precision relative to
  // the camera: every position becomes camera-relative, in double.
  Recenter(scene, s->origin_);
  s->scene_ = std::move(scene);
  s->held_ = true;
  return s;
}

absl::StatusOr<std::shared_ptr<const SceneSource>> SceneSource::FromUpload(std::filesystem::path dir,
                                                                           std::string json_path,
                                                                           MeshResolver resolve) {
  std::shared_ptr<SceneSource> s(new SceneSource());
  s->dir_ = std::move(dir);  // removed with `s`, also when the scene is refused
  std::ifstream in(json_path, std::ios::binary);
  if (!in) return absl::InternalError(absl::StrCat("upload: cannot read the stored scene ", json_path));
  BoundsSink sink;
  auto parsed = StreamScene(in, resolve, sink);
  if (!parsed.ok()) return parsed.status();
  s->origin_ = parsed->scene.camera.position;
  s->ray_reach_ = RayReach(sink.bounds, s->origin_);
  s->elements_ = parsed->elements;
  s->degenerate_dropped_ = parsed->degenerate_dropped;
  Recenter(parsed->scene, s->origin_);
  s->scene_ = std::move(parsed->scene);
  s->json_path_ = std::move(json_path);
  s->resolve_ = std::move(resolve);
  return std::shared_ptr<const SceneSource>(std::move(s));
}

SceneSource::~SceneSource() {
  if (dir_.empty()) return;
  std::error_code ec;
  std::filesystem::remove_all(dir_, ec);
}

// Shares the source's ownership, made when asked: a pointer kept in the
// source itself would own it forever (a cycle).
std::shared_ptr<const ElementStore> SceneSource::store() const {
  return held_ ? std::shared_ptr<const ElementStore>(shared_from_this(), &scene_.elements) : nullptr;
}

absl::Status SceneSource::ForEachElement(const ElementFn& add) const {
  if (held_) {
    for (ElementId id = 0; id < scene_.elements.size(); ++id) TR_RETURN_IF_ERROR(add(id, scene_.elements[id]));
    return absl::OkStatus();
  }
  // The files were validated when they came; they are read again now,
  // as they are read, and must still say the same.
  std::ifstream in(json_path_, std::ios::binary);
  if (!in) return absl::InternalError(absl::StrCat("scene: cannot read the stored scene ", json_path_));
  TranslatingSink sink(-origin_, add);
  auto parsed = StreamScene(in, resolve_, sink);
  if (!parsed.ok()) return parsed.status();
  if (parsed->elements != elements_)
    return absl::InternalError(absl::StrCat("scene: the stored files now give ", parsed->elements,
                                            " elements; they gave ", elements_, " when uploaded"));
  return absl::OkStatus();
}

}  // namespace treeray
