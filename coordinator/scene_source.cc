#include "coordinator/scene_source.h"

#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>
#include <system_error>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "common/interval_rules.h"
#include "common/scene_edits.h"
#include "common/status_macros.h"
#include "coordinator/upload_rules.h"

namespace treeray {

// A folder the scene owns: an upload's files, what edits brought.
struct SceneSource::Folder {
  std::filesystem::path path;
  ~Folder() {
    std::error_code ec;
    if (!path.empty()) std::filesystem::remove_all(path, ec);
  }
};

namespace {

// Counts a streamed scene's elements per object, bounds them in world
// space and samples their boxes for placement's boundaries.
class BoundsSink final : public ElementSink {
 public:
  absl::Status Add(const Element& e) override {
    const Box b = e.Bounds();
    bounds.Extend(b);
    sample->Add(next_id_++, b);
    if (counts.size() <= e.object) counts.resize(e.object + 1, 0);
    ++counts[e.object];
    return absl::OkStatus();
  }
  Box bounds;
  std::vector<uint32_t> counts;
  std::shared_ptr<BoxSample> sample = std::make_shared<BoxSample>();

 private:
  ElementId next_id_ = 0;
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

std::vector<uint32_t> ObjectCounts(const Scene& scene) {
  std::vector<uint32_t> counts(scene.objects.size());
  for (size_t i = 0; i < scene.objects.size(); ++i) counts[i] = scene.objects[i].count;
  return counts;
}

using Json = nlohmann::ordered_json;

// The first element id of each object, and the total last.
std::shared_ptr<const std::vector<uint64_t>> FirstIds(const std::vector<uint32_t>& counts) {
  auto first = std::make_shared<std::vector<uint64_t>>(counts.size() + 1, 0);
  for (size_t i = 0; i < counts.size(); ++i) (*first)[i + 1] = (*first)[i] + counts[i];
  return first;
}

}  // namespace

std::shared_ptr<const SceneSource> SceneSource::FromScene(Scene scene, std::optional<Vec3> origin) {
  std::shared_ptr<SceneSource> s(new SceneSource());
  const Box world = scene.Bounds();
  s->bounds_ = world;
  s->origin_ = origin.value_or(scene.camera.position);
  s->ray_reach_ = RayReach(world, s->origin_);
  s->elements_ = scene.elements.size();
  s->degenerate_dropped_ = scene.DegenerateDropped();
  s->counts_ = std::make_shared<const std::vector<uint32_t>>(ObjectCounts(scene));
  s->first_ = FirstIds(*s->counts_);
  // Geometry far from the world origin keeps its precision relative to
  // the camera: every position becomes camera-relative, in double.
  Recenter(scene, s->origin_);
  s->scene_ = std::move(scene);
  s->held_ = true;
  return s;
}

std::shared_ptr<const SceneSource> SceneSource::FromSceneFile(Scene scene, std::string json_path,
                                                              MeshResolver resolve) {
  auto held = FromScene(std::move(scene));
  auto* s = const_cast<SceneSource*>(held.get());  // just made: not yet shared
  s->editable_ = true;
  s->json_path_ = std::move(json_path);
  s->resolve_ = std::move(resolve);
  return held;
}

namespace {

// Refuses, before anything is parsed, a mesh the upload did not carry or
// may not name (coordinator/upload_rules.h): the scene reads no file of the
// coordinator's own.
absl::Status CheckUploadedMeshes(const std::string& json_path,
                                 const std::map<std::string, std::string>& files) {
  std::ifstream in(json_path, std::ios::binary);
  if (!in) return absl::InternalError("upload: cannot read the stored scene");
  auto refs = SceneMeshReferences(in);
  if (!refs.ok()) return absl::OkStatus();  // malformed JSON: the parse names where
  for (const MeshReference& r : *refs) {
    if (absl::Status named = CheckUploadName(r.file); !named.ok())
      return absl::InvalidArgumentError(
          absl::StrCat(r.json_path, ": ", QuotedName(r.file), " is refused: ", named.message()));
    if (!files.contains(r.file))
      return absl::InvalidArgumentError(
          absl::StrCat(r.json_path, ": ", QuotedName(r.file), " was not sent with the upload"));
  }
  return absl::OkStatus();
}

// An upload's error as its sender knows the files: by the names it sent,
// not by where the coordinator stored them.
absl::Status InSendersTerms(const absl::Status& st, const std::filesystem::path& dir,
                            const std::map<std::string, std::string>& files) {
  if (st.ok()) return st;
  std::string message(st.message());
  for (const auto& [name, path] : files) message = absl::StrReplaceAll(message, {{path, name}});
  message = absl::StrReplaceAll(message, {{dir.string(), "(upload)"}});
  return absl::Status(st.code(), message);
}

}  // namespace

absl::StatusOr<std::shared_ptr<const SceneSource>> SceneSource::FromUpload(
    std::filesystem::path dir, std::string json_path, std::map<std::string, std::string> files) {
  std::shared_ptr<SceneSource> s(new SceneSource());
  {
    absl::MutexLock lock(&s->mu_);
    s->folder_ = std::make_shared<Folder>();
    s->folder_->path = dir;  // removed with `s`, also when the scene is refused
  }
  TR_RETURN_IF_ERROR(CheckUploadedMeshes(json_path, files));
  s->files_ = std::move(files);
  // Whatever the upload did not carry is not read from anywhere.
  s->resolve_ = [](const std::string& f) -> absl::StatusOr<std::string> {
    return absl::InvalidArgumentError(absl::StrCat(QuotedName(f), " was not sent with the upload"));
  };
  std::ifstream in(json_path, std::ios::binary);
  if (!in) return absl::InternalError("upload: cannot read the stored scene");
  BoundsSink sink;
  auto parsed = StreamScene(
      in, [&s](const std::string& f) { return s->Resolve(f); }, sink);
  if (!parsed.ok()) return InSendersTerms(parsed.status(), dir, s->files_);
  s->origin_ = parsed->scene.camera.position;
  s->bounds_ = sink.bounds;
  s->ray_reach_ = RayReach(sink.bounds, s->origin_);
  s->elements_ = parsed->elements;
  s->degenerate_dropped_ = parsed->degenerate_dropped;
  // The sample's boxes as the nodes will see them: camera-relative and
  // padded (close enough for boundaries, which need not be exact).
  sink.sample->MapBoxes([o = s->origin_](const Box& b) {
    return PaddedBox(Box{b.lo - o, b.hi - o});
  });
  {
    absl::MutexLock lock(&s->mu_);
    s->sample_ = std::move(sink.sample);
  }
  s->counts_ = std::make_shared<const std::vector<uint32_t>>(std::move(sink.counts));
  s->first_ = FirstIds(*s->counts_);
  Recenter(parsed->scene, s->origin_);
  s->scene_ = std::move(parsed->scene);
  s->json_path_ = std::move(json_path);
  s->editable_ = true;
  return std::shared_ptr<const SceneSource>(std::move(s));
}

SceneSource::~SceneSource() {
  absl::MutexLock lock(&mu_);
  if (!written_.empty()) {
    std::error_code ec;
    std::filesystem::remove(written_, ec);
  }
}

absl::StatusOr<std::string> SceneSource::Resolve(const std::string& file) const {
  auto it = files_.find(file);
  if (it != files_.end()) return it->second;
  return resolve_(file);
}

// Shares the source's ownership, made when asked: a pointer kept in the
// source itself would own it forever (a cycle).
std::shared_ptr<const ElementStore> SceneSource::store() const {
  return held_ ? std::shared_ptr<const ElementStore>(shared_from_this(), &scene_.elements)
               : nullptr;
}

absl::StatusOr<std::filesystem::path> SceneSource::WorkDir() const {
  absl::MutexLock lock(&mu_);
  if (!folder_) {
    std::string tmpl = (std::filesystem::temp_directory_path() / "treeray-edits-XXXXXX").string();
    if (mkdtemp(tmpl.data()) == nullptr)
      return absl::InternalError("edit: cannot make a folder for the edit's files");
    folder_ = std::make_shared<Folder>();
    folder_->path = tmpl;
  }
  return folder_->path;
}

absl::StatusOr<std::shared_ptr<const SceneDocument>> SceneSource::Document() const {
  {
    absl::MutexLock lock(&mu_);
    if (document_) return document_;
  }
  TR_ASSIGN_OR_RETURN(const std::string path, JsonPath());
  TR_ASSIGN_OR_RETURN(auto doc, SceneDocument::Index(path));
  absl::MutexLock lock(&mu_);
  document_ = std::move(doc);
  return document_;
}

absl::StatusOr<std::string> SceneSource::JsonPath() const {
  if (!json_path_.empty()) return json_path_;
  TR_ASSIGN_OR_RETURN(const std::filesystem::path dir, WorkDir());
  absl::MutexLock lock(&mu_);
  if (!written_.empty()) return written_;
  if (!document_) return absl::InternalError("scene: an edited scene without its document");
  const std::string path =
      (dir / absl::StrCat("scene-", reinterpret_cast<uintptr_t>(this), ".json")).string();
  std::ofstream out(path, std::ios::binary);
  TR_RETURN_IF_ERROR(document_->Write(out));
  out.close();
  if (!out) return absl::InternalError(absl::StrCat("scene: cannot write ", path));
  written_ = path;
  return written_;
}

absl::StatusOr<std::shared_ptr<const BoxSample>> SceneSource::Sample() const {
  {
    absl::MutexLock lock(&mu_);
    if (sample_) return sample_;
  }
  auto sample = std::make_shared<BoxSample>();
  TR_RETURN_IF_ERROR(ForEachElement([&sample](ElementId id, const Element& e) {
    sample->Add(id, PaddedBox(e.Bounds()));
    return absl::OkStatus();
  }));
  absl::MutexLock lock(&mu_);
  sample_ = std::move(sample);
  return sample_;
}

absl::Status SceneSource::ForEachElement(const ElementFn& add) const {
  if (held_) {
    for (ElementId id = 0; id < scene_.elements.size(); ++id)
      TR_RETURN_IF_ERROR(add(id, scene_.elements[id]));
    return absl::OkStatus();
  }
  // The files were validated when they came; they are read again now,
  // as they are read, and must still say the same.
  TR_ASSIGN_OR_RETURN(const std::string path, JsonPath());
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::InternalError(absl::StrCat("scene: cannot read the stored scene ", path));
  TranslatingSink sink(-origin_, add);
  auto parsed = StreamScene(
      in, [this](const std::string& f) { return Resolve(f); }, sink);
  if (!parsed.ok()) return parsed.status();
  if (parsed->elements != elements_)
    return absl::InternalError(absl::StrCat("scene: the stored files now give ", parsed->elements,
                                            " elements; they gave ", elements_,
                                            " when loaded and edited"));
  return absl::OkStatus();
}

namespace {

// The objects an edit names, in file order: the excerpt it works on. An
// inserted object may not take the name of an object outside it.
absl::StatusOr<std::vector<size_t>> ExcerptIndexes(const SceneDocument& document, const Json& ops) {
  const SceneDocument* doc = &document;
  std::vector<size_t> indexes;
  if (ops.is_object() && ops.contains("edits") && ops["edits"].is_array()) {
    absl::flat_hash_set<size_t> named;
    for (const Json& op : ops["edits"]) {
      if (!op.is_object() || !op.contains("name") || !op["name"].is_string()) continue;
      if (auto i = doc->Find(op["name"].get<std::string>())) named.insert(*i);
    }
    indexes.assign(named.begin(), named.end());
    std::sort(indexes.begin(), indexes.end());
    const absl::flat_hash_set<size_t> in_excerpt(indexes.begin(), indexes.end());
    for (size_t k = 0; k < ops["edits"].size(); ++k) {
      const Json& op = ops["edits"][k];
      if (!op.is_object() || op.value("op", "") != "insert" || !op.contains("objects") ||
          !op["objects"].is_array())
        continue;
      for (size_t i = 0; i < op["objects"].size(); ++i) {
        const Json& o = op["objects"][i];
        if (!o.is_object() || !o.contains("name") || !o["name"].is_string()) continue;
        const std::string name = o["name"].get<std::string>();
        if (auto at = doc->Find(name); at && !in_excerpt.contains(*at))
          return absl::InvalidArgumentError(
              absl::StrCat("edits[", k, "].objects[", i, "].name: \"", name,
                           "\" is already the name of an object of the scene"));
      }
    }
  }
  return indexes;
}

// The edited excerpt as the document takes it (its settings, and the text
// of every object whose geometry changed), the settings alone, and the
// objects to parse for their new elements.
struct ExcerptChange {
  SceneDocument::ExcerptEdit edit;
  Json settings_only = Json::object();
  Json reshaped = Json::array();
};
absl::StatusOr<ExcerptChange> ExcerptChangeOf(const EditedScene& edited,
                                              const std::string& excerpt) {
  ExcerptChange c;
  SceneDocument::ExcerptEdit& ee = c.edit;
  Json& settings_only = c.settings_only;
  Json& reshaped = c.reshaped;
  const Json after = Json::parse(edited.json, nullptr, false);
  const Json before = Json::parse(excerpt, nullptr, false);
  if (!after.is_object() || !before.is_object())
    return absl::InternalError("edit: the edited excerpt is not JSON");
  for (auto it = after.begin(); it != after.end(); ++it) {
    if (it.key() == "objects") continue;
    settings_only[it.key()] = it.value();
    if (!ee.settings.empty()) ee.settings += ",";
    ee.settings += Json(it.key()).dump() + ":" + it.value().dump();
  }
  const Json& new_objects = after.contains("objects") ? after["objects"] : Json::array();
  const Json& old_objects = before["objects"];
  for (size_t k = 0; k < new_objects.size(); ++k) {
    ee.origin.push_back(edited.origin[k]);
    ee.text.push_back(edited.reshaped[k] ? new_objects[k].dump() : std::string());
    ee.names.push_back(new_objects[k].is_object() ? new_objects[k].value("name", "") : "");
    if (edited.reshaped[k]) reshaped.push_back(new_objects[k]);
  }
  for (const Json& o : old_objects)
    ee.excerpt_names.push_back(o.is_object() ? o.value("name", "") : "");

  return c;
}

// Pairs a kept, reshaped object's removals with its inserts as moves when
// their counts agree (`old_range`, `new_range`: where each excerpt
// object's elements went in each).
void PairMoves(const std::vector<std::pair<size_t, size_t>>& old_range,
               const std::vector<std::pair<size_t, size_t>>& new_range, SceneEdit& out) {
  const size_t excerpt_size = old_range.size();
  {
    std::vector<char> gone_removal(out.removals.size(), 0), gone_insert(out.inserts.size(), 0);
    for (size_t j = 0; j < excerpt_size; ++j) {
      const auto [ob, oe] = old_range[j];
      const auto [nb, ne] = new_range[j];
      if (oe - ob != ne - nb || oe == ob) continue;
      for (size_t l = 0; l < oe - ob; ++l) {
        out.moves.push_back({out.removals[ob + l].first, out.removals[ob + l].second,
                             out.inserts[nb + l].first, out.inserts[nb + l].second});
        gone_removal[ob + l] = 1;
        gone_insert[nb + l] = 1;
      }
    }
    size_t i = 0;
    std::erase_if(out.removals, [&](const auto&) { return gone_removal[i++] != 0; });
    i = 0;
    std::erase_if(out.inserts, [&](const auto&) { return gone_insert[i++] != 0; });
  }
}

// Kept ids [first, ...) as they are after the edit: `ranges` of those
// that stay, `shifted` when one moved. `kept[j]`, `kept_reshaped[j]`: of
// excerpt object j.
std::vector<IdRange> Renumbering(size_t object_count, const std::vector<size_t>& indexes,
                                 const std::vector<char>& kept,
                                 const std::vector<char>& kept_reshaped,
                                 const std::vector<uint32_t>& counts,
                                 const std::vector<uint64_t>& first,
                                 const std::vector<uint64_t>& new_first) {
  bool shifted = false;
  size_t j = 0, now = 0;  // excerpt cursor, index after the edit
  std::vector<IdRange> ranges;
  for (size_t i = 0; i < object_count; ++i) {
    const bool in_excerpt = j < indexes.size() && indexes[j] == i;
    const bool stays = !in_excerpt || (kept[j] && !kept_reshaped[j]);
    const bool exists = !in_excerpt || kept[j];
    if (in_excerpt) ++j;
    if (stays) {
      const uint32_t c = i < counts.size() ? counts[i] : 0;
      const ElementId a = static_cast<ElementId>(first[i]),
                      b = static_cast<ElementId>(new_first[now]);
      shifted |= a != b;
      if (c > 0) {
        if (!ranges.empty() && ranges.back().first + ranges.back().count == a &&
            ranges.back().to + ranges.back().count == b)
          ranges.back().count += c;
        else
          ranges.push_back({a, c, b});
      }
    }
    if (exists) ++now;
  }
  if (!shifted) ranges.clear();
  return ranges;
}

// What leaves: every element of the excerpt's removed and reshaped
// objects (`old`: the excerpt parsed as it was), with the box the tree
// holds it by; `old_range[j]`: where a kept, reshaped object's went.
absl::Status AddRemovals(const Scene& old, const std::vector<size_t>& indexes,
                         const std::vector<uint32_t>& counts, const std::vector<uint64_t>& first,
                         const std::vector<char>& kept, const std::vector<char>& kept_reshaped,
                         const Vec3& origin_, SceneEdit& out, uint64_t& dropped,
                         std::vector<std::pair<size_t, size_t>>& old_range) {
  for (size_t j = 0; j < indexes.size(); ++j) {
    const ObjectInfo& info = old.objects[j];
    const uint32_t held = indexes[j] < counts.size() ? counts[indexes[j]] : 0;
    if (info.count != held)
      return absl::InternalError(absl::StrCat("edit: object ", indexes[j], " now gives ",
                                              info.count, " elements; it gave ", held));
    if (kept[j] && !kept_reshaped[j]) continue;
    dropped -= info.degenerate_dropped;
    if (kept[j]) old_range[j] = {out.removals.size(), out.removals.size() + info.count};
    for (uint32_t l = 0; l < info.count; ++l) {
      Element e = old.elements[info.first + l];
      e.Translate(-origin_);
      out.removals.emplace_back(static_cast<ElementId>(first[indexes[j]] + l),
                                PaddedBox(e.Bounds()));
    }
  }
  return absl::OkStatus();
}

// Elements per object after the edit, and the ids they start at (the
// kept objects' counts, a reshaped one's from `fresh`, inserted ones last).
absl::Status NewCounts(size_t object_count, const std::vector<size_t>& indexes,
                       const std::vector<char>& kept, const std::vector<int>& slot_of,
                       const std::vector<int>& inserted, const std::vector<uint32_t>& counts,
                       const Scene& fresh, size_t reshaped,
                       std::shared_ptr<const std::vector<uint32_t>>& new_counts_shared,
                       std::shared_ptr<const std::vector<uint64_t>>& new_first_shared) {
  auto new_counts = std::make_shared<std::vector<uint32_t>>();
  new_counts->reserve(object_count + reshaped);
  size_t j = 0;  // the next excerpt object
  for (size_t i = 0; i < object_count; ++i) {
    const uint32_t c = i < counts.size() ? counts[i] : 0;
    if (j < indexes.size() && indexes[j] == i) {
      if (kept[j]) new_counts->push_back(slot_of[j] >= 0 ? fresh.objects[slot_of[j]].count : c);
      ++j;
      continue;
    }
    new_counts->push_back(c);
  }
  for (int r : inserted) new_counts->push_back(fresh.objects[r].count);
  auto new_first = std::make_shared<std::vector<uint64_t>>(new_counts->size() + 1, 0);
  for (size_t i = 0; i < new_counts->size(); ++i)
    (*new_first)[i + 1] = (*new_first)[i] + (*new_counts)[i];
  if (new_first->back() >= 0xFFFFFFF0u)
    return absl::InvalidArgumentError("edit: too many elements");
  new_counts_shared = std::move(new_counts);
  new_first_shared = std::move(new_first);
  return absl::OkStatus();
}

// Reshaped entries in order, with the object index each has now (a kept
// one's index less the removed before it; inserted ones last) and the
// excerpt object each came from (-1 = inserted).
void NewIndexes(size_t object_count, const std::vector<size_t>& indexes,
                const std::vector<char>& kept, const std::vector<int>& origin,
                const std::vector<bool>& reshaped, std::vector<size_t>& index_now,
                std::vector<int>& origin_of) {
  std::vector<size_t> excerpt_now(indexes.size(), 0);
  size_t removed = 0;
  for (size_t j = 0; j < indexes.size(); ++j) {
    if (kept[j])
      excerpt_now[j] = indexes[j] - removed;
    else
      ++removed;
  }
  size_t now = object_count - removed;
  for (size_t k = 0; k < origin.size(); ++k) {
    if (!reshaped[k]) continue;
    index_now.push_back(origin[k] >= 0 ? excerpt_now[origin[k]] : now++);
    origin_of.push_back(origin[k]);
  }
}

// What enters: the reshaped objects' elements (`fresh`, parsed with the
// edited settings) under their ids after the edit; `new_range[j]`: where
// kept excerpt object j's went.
void AddInserts(const Scene& fresh, const std::vector<size_t>& index_now,
                const std::vector<int>& origin_of, const std::vector<uint64_t>& new_first,
                const Vec3& origin_, SceneEdit& out, uint64_t& dropped, Box& bounds,
                std::vector<std::pair<size_t, size_t>>& new_range) {
  for (size_t r = 0; r < index_now.size(); ++r) {
    const ObjectInfo& info = fresh.objects[r];
    dropped += info.degenerate_dropped;
    if (origin_of[r] >= 0)
      new_range[origin_of[r]] = {out.inserts.size(), out.inserts.size() + info.count};
    for (uint32_t l = 0; l < info.count; ++l) {
      Element e = fresh.elements[info.first + l];
      bounds.Extend(e.Bounds());
      e.Translate(-origin_);
      e.object = static_cast<uint32_t>(index_now[r]);
      out.inserts.emplace_back(static_cast<ElementId>(new_first[index_now[r]] + l), e);
    }
  }
}

// Which reshaped entry each excerpt object became (`slot_of`, -1: none),
// the entries that are inserted objects, and whether the edit keeps every
// object and every count (then no id changes).
bool SameStructure(const std::vector<size_t>& indexes, const std::vector<int>& origin,
                   const std::vector<bool>& reshaped, const std::vector<char>& kept,
                   const std::vector<uint32_t>& counts, const Scene& fresh,
                   std::vector<int>& slot_of, std::vector<int>& inserted) {
  slot_of.assign(indexes.size(), -1);
  for (size_t k = 0, r = 0; k < origin.size(); ++k) {
    if (!reshaped[k]) continue;
    if (origin[k] >= 0)
      slot_of[origin[k]] = static_cast<int>(r);
    else
      inserted.push_back(static_cast<int>(r));
    ++r;
  }
  bool same_structure = inserted.empty();
  for (size_t j = 0; j < indexes.size() && same_structure; ++j)
    same_structure =
        kept[j] && (slot_of[j] < 0 || fresh.objects[slot_of[j]].count == counts[indexes[j]]);
  return same_structure;
}

// `base`, where the edit's own mesh files come first.
MeshResolver WithFiles(std::map<std::string, std::string> files, MeshResolver base) {
  return [files = std::move(files),
          base = std::move(base)](const std::string& f) -> absl::StatusOr<std::string> {
    auto it = files.find(f);
    if (it != files.end()) return it->second;
    return base(f);
  };
}

// Objects after the last that gave an element gave none: counts (and
// first ids) for all `object_count` of them.
void PadCounts(size_t object_count, std::shared_ptr<const std::vector<uint32_t>>& counts,
               std::shared_ptr<const std::vector<uint64_t>>& first) {
  if (counts->size() >= object_count) return;
  auto padded = std::make_shared<std::vector<uint32_t>>(*counts);
  padded->resize(object_count, 0);
  first = FirstIds(*padded);
  counts = std::move(padded);
}

}  // namespace

absl::StatusOr<SceneEdit> SceneSource::Edit(
    const std::string& edits_json, const std::map<std::string, std::string>& new_files) const {
  absl::StatusOr<SceneEdit> edit = EditIn(edits_json, new_files);
  if (edit.ok()) return edit;
  // Said in the sender's names, not where this process keeps the files.
  std::map<std::string, std::string> files = files_;
  for (const auto& [name, path] : new_files) files.emplace(name, path);
  std::filesystem::path dir;
  {
    absl::MutexLock lock(&mu_);
    if (folder_) dir = folder_->path;
  }
  absl::Status st = InSendersTerms(
      edit.status(), dir.empty() ? std::filesystem::path("/nonexistent") : dir, files);
  for (const auto& [name, path] : new_files)
    st = InSendersTerms(st, std::filesystem::path(path).parent_path(), {});
  return st;
}

void SceneSource::InheritInto(SceneSource& next) const {
  next.editable_ = true;
  next.resolve_ = resolve_;
  next.origin_ = origin_;
  std::shared_ptr<Folder> folder;
  {
    absl::MutexLock lock(&mu_);
    folder = folder_;
  }
  absl::MutexLock lock(&next.mu_);
  next.folder_ = std::move(folder);
}

absl::StatusOr<SceneEdit> SceneSource::EditIn(
    const std::string& edits_json, const std::map<std::string, std::string>& new_files) const {
  if (!editable_)
    return absl::FailedPreconditionError("edit: this scene was loaded without its file");
  TR_ASSIGN_OR_RETURN(std::shared_ptr<const SceneDocument> doc, Document());
  const Json ops = Json::parse(edits_json, nullptr, /*allow_exceptions=*/false);
  TR_ASSIGN_OR_RETURN(const std::vector<size_t> indexes, ExcerptIndexes(*doc, ops));
  TR_ASSIGN_OR_RETURN(const std::string excerpt, doc->Excerpt(indexes));
  std::map<std::string, std::string> files = files_;
  for (const auto& [name, path] : new_files)
    files.emplace(name, path);  // the scene's own names stay
  const MeshResolver base_resolve = resolve_;
  const MeshResolver resolve = WithFiles(files, base_resolve);
  TR_ASSIGN_OR_RETURN(EditedScene edited, ApplyEdits(excerpt, edits_json, resolve));

  TR_ASSIGN_OR_RETURN(ExcerptChange change, ExcerptChangeOf(edited, excerpt));
  const SceneDocument::ExcerptEdit& ee = change.edit;
  const Json& settings_only = change.settings_only;
  const Json& reshaped = change.reshaped;

  SceneEdit out;
  out.operations = edited.operations;
  out.objects_changed = edited.objects_changed;
  out.lights_changed = edited.lights_changed;
  out.camera_changed = edited.camera_changed;
  auto next = std::shared_ptr<SceneSource>(new SceneSource());
  {
    absl::MutexLock lock(&next->mu_);
    next->document_ = doc->Edited(indexes, ee);
  }

  // What leaves: every element of the excerpt's removed and reshaped
  // objects, with the box the tree holds it by.
  // Objects after the last that gave an element gave none.
  std::shared_ptr<const std::vector<uint32_t>> counts_now = counts_;
  std::shared_ptr<const std::vector<uint64_t>> first_now = first_;
  PadCounts(doc->object_count(), counts_now, first_now);
  const std::vector<uint32_t>& counts = *counts_now;
  const std::vector<uint64_t>& first = *first_now;
  // Per excerpt object: whether it is kept, and kept but reshaped.
  std::vector<char> kept(indexes.size(), 0), kept_reshaped(indexes.size(), 0);
  for (size_t k = 0; k < ee.origin.size(); ++k)
    if (ee.origin[k] >= 0) {
      kept[ee.origin[k]] = 1;
      kept_reshaped[ee.origin[k]] = edited.reshaped[k];
    }
  uint64_t dropped = degenerate_dropped_;
  // Where each kept, reshaped excerpt object's elements went in the
  // removals and came back in the inserts: paired as moves when their
  // counts agree.
  std::vector<std::pair<size_t, size_t>> old_range(indexes.size(), {0, 0}),
      new_range(indexes.size(), {0, 0});
  {
    TR_ASSIGN_OR_RETURN(Scene old, ParseScene(excerpt, resolve));
    TR_RETURN_IF_ERROR(AddRemovals(old, indexes, counts, first, kept, kept_reshaped, origin_, out,
                                   dropped, old_range));
  }
  // What enters: the reshaped objects' elements, parsed with the edited
  // settings.
  Json probe = settings_only;
  probe["objects"] = reshaped;
  TR_ASSIGN_OR_RETURN(Scene fresh, ParseScene(probe.dump(), resolve));
  // Elements per object after the edit, and the ids they start at. An
  // edit that removes and inserts no object and keeps every moved one's
  // count keeps them all (and every id): nothing here is of the scene's size.
  std::vector<int> slot_of;   // excerpt object -> its reshaped entry
  std::vector<int> inserted;  // reshaped entries of inserted objects
  const bool same_structure =
      SameStructure(indexes, ee.origin, edited.reshaped, kept, counts, fresh, slot_of, inserted);
  std::shared_ptr<const std::vector<uint32_t>> new_counts_shared = counts_now;
  std::shared_ptr<const std::vector<uint64_t>> new_first_shared = first_now;
  if (!same_structure)
    TR_RETURN_IF_ERROR(NewCounts(doc->object_count(), indexes, kept, slot_of, inserted, counts,
                                 fresh, reshaped.size(), new_counts_shared, new_first_shared));
  const std::vector<uint64_t>& new_first = *new_first_shared;
  // Kept ids: renumbered when an object before them left or changed its
  // element count.
  if (!same_structure)
    out.renumber =
        Renumbering(doc->object_count(), indexes, kept, kept_reshaped, counts, first, new_first);
  Box bounds = bounds_;
  {
    std::vector<size_t> index_now;
    std::vector<int> origin_of;  // per reshaped entry: its excerpt object, -1 = inserted
    NewIndexes(doc->object_count(), indexes, kept, ee.origin, edited.reshaped, index_now,
               origin_of);
    AddInserts(fresh, index_now, origin_of, new_first, origin_, out, dropped, bounds, new_range);
  }
  PairMoves(old_range, new_range, out);
  // The scene after the edit: its settings, in the frame it was loaded in.
  Scene settings = std::move(fresh);
  settings.elements = ElementStore();
  settings.objects.clear();
  bounds.Extend(Box{settings.camera.position, settings.camera.position});
  Recenter(settings, origin_);
  next->scene_ = std::move(settings);
  next->files_ = std::move(files);
  next->elements_ = new_first.back();
  next->degenerate_dropped_ = dropped;
  next->bounds_ = bounds;
  next->ray_reach_ = RayReach(bounds, origin_);
  next->counts_ = std::move(new_counts_shared);
  next->first_ = std::move(new_first_shared);
  InheritInto(*next);
  out.next = std::move(next);
  return out;
}

}  // namespace treeray
