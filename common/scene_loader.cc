#include "common/scene_loader.h"

#include <malloc.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <sstream>

#include "absl/container/flat_hash_map.h"
#include "absl/container/flat_hash_set.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/mesh_loader.h"
#include "common/model_loader.h"
#include "common/status_macros.h"

namespace treeray {
namespace {

using Json = nlohmann::json;

absl::Status PathError(const std::string& path, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", what));
}

// Tracks the JSON path while nlohmann parses, to report a key given twice
// in one object with its path (nlohmann itself keeps the last silently).
// Builds the DOM through nlohmann's SAX interface, checking for duplicate
// keys and tracking the JSON path on the way. (nlohmann's parser callback
// would do the same, but its end_object rescans the parent container for
// discarded values, which makes a 1e6-element array quadratic.)
class GuardedDomParser {
 public:
  explicit GuardedDomParser(Json& root) : dom_(root, /*allow_exceptions=*/false) {}

  // Each element of the top-level "objects" array goes to `on_object`
  // as soon as it is complete, and is dropped (the DOM keeps an empty
  // array), provided `ready` says so when the array starts (the materials
  // the objects name must be known by then); else it stays in the DOM.
  void StreamObjects(std::function<absl::StatusOr<bool>()> ready,
                     std::function<absl::Status(const Json&, size_t)> on_object) {
    ready_ = std::move(ready);
    on_object_ = std::move(on_object);
  }
  // An error of the streamed objects or of `ready`; parsing stopped there.
  const absl::Status& stream_status() const { return stream_status_; }

  bool null() {
    return Scalar([](auto& p) { return p.null(); });
  }
  bool boolean(bool v) {
    return Scalar([v](auto& p) { return p.boolean(v); });
  }
  bool number_integer(Json::number_integer_t v) {
    return Scalar([v](auto& p) { return p.number_integer(v); });
  }
  bool number_unsigned(Json::number_unsigned_t v) {
    return Scalar([v](auto& p) { return p.number_unsigned(v); });
  }
  bool number_float(Json::number_float_t v, const std::string& s) {
    return Scalar([v, &s](auto& p) { return p.number_float(v, s); });
  }
  bool string(std::string& v) {
    return Scalar([&v](auto& p) { return p.string(v); });
  }
  bool binary(Json::binary_t& v) {
    return Scalar([&v](auto& p) { return p.binary(v); });
  }
  bool start_object(std::size_t n) {
    const bool element = AtStreamedElement();
    frames_.push_back({false, 0, "", {}});
    if (sub_depth_ > 0 || element) {
      if (element) sub_.emplace(elem_, /*allow_exceptions=*/false);
      ++sub_depth_;
      return sub_->start_object(n);
    }
    return dom_.start_object(n);
  }
  bool key(std::string& k) {
    Frame& f = frames_.back();
    f.key = k;
    if (!f.keys.insert(f.key).second) {
      error_ = absl::StrCat(Path(), ": key given twice");
      return false;
    }
    return sub_depth_ > 0 ? sub_->key(k) : dom_.key(k);
  }
  bool end_object() {
    frames_.pop_back();
    if (sub_depth_ > 0) return EndSub(sub_->end_object());
    return Value(dom_.end_object());
  }
  bool start_array(std::size_t n) {
    const bool element = AtStreamedElement();
    const bool objects = !element && sub_depth_ == 0 && frames_.size() == 1 &&
                         !frames_[0].is_array && frames_[0].key == "objects" && on_object_;
    frames_.push_back({true, 0, "", {}});
    if (sub_depth_ > 0 || element) {
      if (element) sub_.emplace(elem_, /*allow_exceptions=*/false);
      ++sub_depth_;
      return sub_->start_array(n);
    }
    if (objects) {
      absl::StatusOr<bool> go = ready_();
      if (!go.ok()) {
        stream_status_ = go.status();
        return false;
      }
      streaming_ = *go;
    }
    return dom_.start_array(n);
  }
  bool end_array() {
    frames_.pop_back();
    if (sub_depth_ > 0) return EndSub(sub_->end_array());
    if (streaming_ && frames_.size() == 1) streaming_ = false;
    return Value(dom_.end_array());
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception& ex) {
    parse_error_ = ex.what();
    return false;
  }

  const std::string& error() const { return error_; }
  const std::string& parse_error_message() const { return parse_error_; }
  // Where the parser was when it stopped (for number overflow and syntax
  // errors, which nlohmann reports with a byte offset only).
  std::string Where() const { return Path(); }

 private:
  struct Frame {
    bool is_array;
    int index;
    std::string key;
    std::set<std::string> keys;
  };
  bool Value(bool ok) {
    if (!frames_.empty() && frames_.back().is_array) ++frames_.back().index;
    return ok;
  }
  // The next value is an element of the streamed objects array.
  bool AtStreamedElement() const { return streaming_ && sub_depth_ == 0 && frames_.size() == 2; }
  template <typename F>
  bool Scalar(F to) {
    if (sub_depth_ > 0) return Value(to(*sub_));
    if (AtStreamedElement()) {
      Json e;
      nlohmann::detail::json_sax_dom_parser<Json> p(e, /*allow_exceptions=*/false);
      return Value(to(p) && Deliver(e));
    }
    return Value(to(dom_));
  }
  bool EndSub(bool ok) {
    if (--sub_depth_ == 0) {
      ok = ok && Deliver(elem_);
      sub_.reset();
      elem_ = Json();
    }
    return Value(ok);
  }
  bool Deliver(const Json& e) {
    stream_status_ = on_object_(e, static_cast<size_t>(frames_.back().index));
    return stream_status_.ok();
  }
  std::string Path() const {
    std::string p;
    for (const Frame& f : frames_) {
      if (f.is_array) {
        absl::StrAppend(&p, "[", f.index, "]");
      } else if (!f.key.empty()) {
        absl::StrAppend(&p, p.empty() ? "" : ".", f.key);
      }
    }
    return p.empty() ? "(root)" : p;
  }
  nlohmann::detail::json_sax_dom_parser<Json> dom_;
  std::function<absl::StatusOr<bool>()> ready_;
  std::function<absl::Status(const Json&, size_t)> on_object_;
  bool streaming_ = false;
  int sub_depth_ = 0;  // > 0 inside a streamed element
  Json elem_;
  std::optional<nlohmann::detail::json_sax_dom_parser<Json>> sub_;
  absl::Status stream_status_;
  std::vector<Frame> frames_;
  std::string error_;
  std::string parse_error_;
};

std::string Join(const std::string& path, const std::string& key) {
  return path.empty() ? key : absl::StrCat(path, ".", key);
}

// A JSON object being read, with its path; remembers which keys are allowed.
class ObjectReader {
 public:
  static absl::StatusOr<ObjectReader> Make(const Json& j, std::string path,
                                           const std::vector<const char*>& allowed) {
    if (!j.is_object()) return PathError(path.empty() ? "(root)" : path, "expected an object");
    for (auto it = j.begin(); it != j.end(); ++it) {
      bool ok = false;
      for (const char* a : allowed) ok = ok || it.key() == a;
      if (!ok) return PathError(Join(path, it.key()), "unknown field");
    }
    return ObjectReader(j, std::move(path));
  }

  bool Has(const char* key) const { return j_->contains(key); }
  const Json& Get(const char* key) const { return (*j_)[key]; }
  std::string PathOf(const char* key) const { return Join(path_, key); }
  const std::string& path() const { return path_; }

  absl::Status Require(const char* key) const {
    if (!Has(key)) return PathError(PathOf(key), "required field missing");
    return absl::OkStatus();
  }

  absl::StatusOr<double> Number(const char* key, double def) const {
    if (!Has(key)) return def;
    return NumberAt(Get(key), PathOf(key));
  }

  // Integral count within [lo, hi].
  absl::StatusOr<int64_t> Integer(const char* key, int64_t def, int64_t lo, int64_t hi) const {
    if (!Has(key)) return def;
    const Json& v = Get(key);
    std::string p = PathOf(key);
    TR_ASSIGN_OR_RETURN(double d, NumberAt(v, p));
    if (d != std::floor(d)) return PathError(p, "must be an integer");
    if (d < static_cast<double>(lo) || d > static_cast<double>(hi))
      return PathError(p, absl::StrCat("out of range: ", d, " (allowed ", lo, "..", hi, ")"));
    return static_cast<int64_t>(d);
  }

  absl::StatusOr<Vec3> Vector(const char* key, Vec3 def) const {
    if (!Has(key)) return def;
    return VectorAt(Get(key), PathOf(key));
  }

  absl::StatusOr<Vec3> Color(const char* key, Vec3 def) const {
    TR_ASSIGN_OR_RETURN(Vec3 c, Vector(key, def));
    for (int i = 0; i < 3; ++i)
      if (c[i] < 0)
        return PathError(absl::StrCat(PathOf(key), "[", i, "]"), "colour components must be >= 0");
    return c;
  }

  absl::StatusOr<std::string> String(const char* key, std::string def) const {
    if (!Has(key)) return def;
    const Json& v = Get(key);
    if (!v.is_string()) return PathError(PathOf(key), "expected a string");
    return v.get<std::string>();
  }

  absl::StatusOr<bool> Bool(const char* key, bool def) const {
    if (!Has(key)) return def;
    const Json& v = Get(key);
    if (!v.is_boolean()) return PathError(PathOf(key), "expected true or false");
    return v.get<bool>();
  }

  static absl::StatusOr<double> NumberAt(const Json& v, const std::string& p) {
    if (!v.is_number()) return PathError(p, "expected a number");
    double d = v.get<double>();
    if (!std::isfinite(d)) return PathError(p, "number is not finite");
    return d;
  }

  static absl::StatusOr<Vec3> VectorAt(const Json& v, const std::string& p) {
    if (!v.is_array() || v.size() != 3) return PathError(p, "expected an array of 3 numbers");
    Vec3 r;
    for (int i = 0; i < 3; ++i) {
      TR_ASSIGN_OR_RETURN(r[i], NumberAt(v[i], absl::StrCat(p, "[", i, "]")));
    }
    return r;
  }

 private:
  ObjectReader(const Json& j, std::string path) : j_(&j), path_(std::move(path)) {}
  const Json* j_;
  std::string path_;
};

absl::StatusOr<Falloff> ReadFalloff(const ObjectReader& r) {
  TR_ASSIGN_OR_RETURN(std::string f, r.String("falloff", "none"));
  if (f == "none") return Falloff::kNone;
  if (f == "inverse_square") return Falloff::kInverseSquare;
  return PathError(r.PathOf("falloff"),
                   absl::StrCat("unknown falloff '", f, "' (none or inverse_square)"));
}

absl::Status ReadImage(const Json& root, Scene& s) {
  TR_ASSIGN_OR_RETURN(ObjectReader r,
                      ObjectReader::Make(root["image"], "image", {"width", "height"}));
  TR_RETURN_IF_ERROR(r.Require("width"));
  TR_RETURN_IF_ERROR(r.Require("height"));
  TR_ASSIGN_OR_RETURN(s.image.width, r.Integer("width", 0, 1, 16384));
  TR_ASSIGN_OR_RETURN(s.image.height, r.Integer("height", 0, 1, 16384));
  return absl::OkStatus();
}

absl::Status ReadCamera(const Json& root, Scene& s) {
  TR_ASSIGN_OR_RETURN(
      ObjectReader r,
      ObjectReader::Make(root["camera"], "camera", {"position", "look_at", "up", "vfov_deg"}));
  for (const char* k : {"position", "look_at", "vfov_deg"}) TR_RETURN_IF_ERROR(r.Require(k));
  CameraSpec& c = s.camera;
  TR_ASSIGN_OR_RETURN(c.position, r.Vector("position", {}));
  TR_ASSIGN_OR_RETURN(c.look_at, r.Vector("look_at", {}));
  TR_ASSIGN_OR_RETURN(c.up, r.Vector("up", Vec3(0, 1, 0)));
  TR_ASSIGN_OR_RETURN(c.vfov_deg, r.Number("vfov_deg", 0));
  if (c.look_at == c.position)
    return PathError("camera.look_at", "must differ from camera.position");
  Vec3 f = glm::normalize(c.look_at - c.position);
  if (!IsFinite(f)) return PathError("camera.look_at", "viewing direction is not finite");
  if (glm::length(c.up) == 0 || glm::length(glm::cross(f, glm::normalize(c.up))) == 0)
    return PathError("camera.up", "must not be parallel to the viewing direction");
  if (!(c.vfov_deg > 0 && c.vfov_deg < 180))
    return PathError("camera.vfov_deg",
                     absl::StrCat("out of range: ", c.vfov_deg, " (allowed (0, 180))"));
  return absl::OkStatus();
}

absl::Status ReadRender(const Json& root, Scene& s) {
  if (!root.contains("render")) return absl::OkStatus();
  TR_ASSIGN_OR_RETURN(ObjectReader r, ObjectReader::Make(root["render"], "render",
                                                         {"max_depth", "spp", "seed", "background",
                                                          "ambient", "min_weight"}));
  RenderSettings& st = s.render;
  TR_ASSIGN_OR_RETURN(st.max_depth, r.Integer("max_depth", 5, 0, 64));
  TR_ASSIGN_OR_RETURN(st.spp, r.Integer("spp", 1, 1, 65536));
  TR_ASSIGN_OR_RETURN(int64_t seed, r.Integer("seed", 0, 0, 4294967295LL));
  st.seed = static_cast<uint32_t>(seed);
  TR_ASSIGN_OR_RETURN(st.background, r.Color("background", Vec3(0)));
  TR_ASSIGN_OR_RETURN(st.ambient, r.Color("ambient", Vec3(0)));
  TR_ASSIGN_OR_RETURN(st.min_weight, r.Number("min_weight", 0));
  if (st.min_weight < 0) return PathError("render.min_weight", "must be >= 0");
  return absl::OkStatus();
}

absl::Status ReadMaterials(const Json& root, Scene& s,
                           absl::flat_hash_map<std::string, MaterialId>& by_name) {
  s.materials.push_back(Material{.name = "(default)"});
  if (!root.contains("materials")) return absl::OkStatus();
  const Json& mats = root["materials"];
  if (!mats.is_object()) return PathError("materials", "expected an object (name -> material)");
  for (auto it = mats.begin(); it != mats.end(); ++it) {
    std::string path = absl::StrCat("materials.", it.key());
    TR_ASSIGN_OR_RETURN(ObjectReader r,
                        ObjectReader::Make(it.value(), path,
                                           {"diffuse", "specular", "shininess", "reflect",
                                            "transmit", "ior", "fresnel", "emission"}));
    Material m;
    m.name = it.key();
    TR_ASSIGN_OR_RETURN(m.diffuse, r.Color("diffuse", Vec3(0.8)));
    TR_ASSIGN_OR_RETURN(m.specular, r.Color("specular", Vec3(0)));
    TR_ASSIGN_OR_RETURN(m.shininess, r.Number("shininess", 32));
    if (m.shininess < 0) return PathError(r.PathOf("shininess"), "must be >= 0");
    TR_ASSIGN_OR_RETURN(m.reflect, r.Color("reflect", Vec3(0)));
    TR_ASSIGN_OR_RETURN(m.transmit, r.Color("transmit", Vec3(0)));
    TR_ASSIGN_OR_RETURN(m.ior, r.Number("ior", 1.5));
    if (!(m.ior > 0)) return PathError(r.PathOf("ior"), "must be > 0");
    TR_ASSIGN_OR_RETURN(m.fresnel, r.Bool("fresnel", false));
    TR_ASSIGN_OR_RETURN(m.emission, r.Color("emission", Vec3(0)));
    by_name[m.name] = static_cast<MaterialId>(s.materials.size());
    s.materials.push_back(std::move(m));
  }
  return absl::OkStatus();
}

absl::Status ReadLights(const Json& root, Scene& s) {
  if (!root.contains("lights")) return absl::OkStatus();
  const Json& lights = root["lights"];
  if (!lights.is_array()) return PathError("lights", "expected an array");
  for (size_t i = 0; i < lights.size(); ++i) {
    std::string path = absl::StrCat("lights[", i, "]");
    const Json& j = lights[i];
    if (!j.is_object()) return PathError(path, "expected an object");
    if (!j.contains("type")) return PathError(path + ".type", "required field missing");
    if (!j["type"].is_string()) return PathError(path + ".type", "expected a string");
    std::string type = j["type"].get<std::string>();
    Light l;
    if (type == "point") {
      TR_ASSIGN_OR_RETURN(ObjectReader r,
                          ObjectReader::Make(j, path, {"type", "position", "color", "falloff"}));
      TR_RETURN_IF_ERROR(r.Require("position"));
      l.type = Light::Type::kPoint;
      TR_ASSIGN_OR_RETURN(l.position, r.Vector("position", {}));
      TR_ASSIGN_OR_RETURN(l.color, r.Color("color", Vec3(1)));
      TR_ASSIGN_OR_RETURN(l.falloff, ReadFalloff(r));
    } else if (type == "directional") {
      TR_ASSIGN_OR_RETURN(ObjectReader r,
                          ObjectReader::Make(j, path, {"type", "direction", "color"}));
      TR_RETURN_IF_ERROR(r.Require("direction"));
      l.type = Light::Type::kDirectional;
      TR_ASSIGN_OR_RETURN(Vec3 d, r.Vector("direction", {}));
      if (d == Vec3(0)) return PathError(r.PathOf("direction"), "must be non-zero");
      l.direction = glm::normalize(d);
      TR_ASSIGN_OR_RETURN(l.color, r.Color("color", Vec3(1)));
    } else if (type == "quad") {
      TR_ASSIGN_OR_RETURN(ObjectReader r, ObjectReader::Make(j, path,
                                                             {"type", "corner", "edge1", "edge2",
                                                              "color", "samples", "falloff"}));
      for (const char* k : {"corner", "edge1", "edge2"}) TR_RETURN_IF_ERROR(r.Require(k));
      l.type = Light::Type::kQuad;
      TR_ASSIGN_OR_RETURN(l.corner, r.Vector("corner", {}));
      TR_ASSIGN_OR_RETURN(l.edge1, r.Vector("edge1", {}));
      TR_ASSIGN_OR_RETURN(l.edge2, r.Vector("edge2", {}));
      if (glm::cross(l.edge1, l.edge2) == Vec3(0))
        return PathError(r.PathOf("edge2"), "edge1 x edge2 must be non-zero");
      TR_ASSIGN_OR_RETURN(l.color, r.Color("color", Vec3(1)));
      TR_ASSIGN_OR_RETURN(l.samples, r.Integer("samples", 16, 1, 4096));
      TR_ASSIGN_OR_RETURN(l.falloff, ReadFalloff(r));
    } else {
      return PathError(path + ".type", absl::StrCat("unknown light type '", type,
                                                    "' (point, directional or quad)"));
    }
    s.lights.push_back(l);
  }
  return absl::OkStatus();
}

// Reads a 4x4 row-major transform; returns it as a glm column-major dmat4.
absl::StatusOr<glm::dmat4> ReadTransform(const ObjectReader& r) {
  if (!r.Has("transform")) return glm::dmat4(1.0);
  const Json& t = r.Get("transform");
  std::string p = r.PathOf("transform");
  if (!t.is_array() || t.size() != 16) return PathError(p, "expected an array of 16 numbers");
  double m[16];
  for (int i = 0; i < 16; ++i) {
    TR_ASSIGN_OR_RETURN(m[i], ObjectReader::NumberAt(t[i], absl::StrCat(p, "[", i, "]")));
  }
  if (m[12] != 0 || m[13] != 0 || m[14] != 0 || m[15] != 1)
    return PathError(p, "last row must be [0, 0, 0, 1]");
  glm::dmat4 g(1.0);
  for (int row = 0; row < 4; ++row)
    for (int col = 0; col < 4; ++col) g[col][row] = m[row * 4 + col];
  if (glm::determinant(g) == 0) return PathError(p, "determinant must be non-zero");
  return g;
}

bool IsDegenerate(const Vec3& v0, const Vec3& v1, const Vec3& v2) {
  double e = std::max(
      {glm::dot(v1 - v0, v1 - v0), glm::dot(v2 - v1, v2 - v1), glm::dot(v0 - v2, v0 - v2)});
  return glm::length(glm::cross(v1 - v0, v2 - v0)) <= 1e-12 * e;
}

Vec3 SafeNormalize(const Vec3& n) {
  double len = glm::length(n);
  return len > 0 && std::isfinite(len) ? n / len : Vec3(0);
}

// The element a triangle of the file is, unless it is degenerate.
std::optional<Element> TriangleElement(MaterialId mat, uint32_t object_index,
                                       const std::array<Vec3, 3>& v,
                                       const std::array<Vec3, 3>* normals, bool flip) {
  if (IsDegenerate(v[0], v[1], v[2])) return std::nullopt;
  Element e;
  e.kind = ElementKind::kTriangle;
  e.material = mat;
  e.object = object_index;
  e.v = v;
  e.flip_normal = flip;
  if (normals != nullptr) {
    e.smooth = true;
    for (int k = 0; k < 3; ++k) e.n[k] = SafeNormalize((*normals)[k]);
  }
  return e;
}

// The sink of a whole parse: the scene's own store, a mesh's vertices
// and normals shared by its triangles there as in the file.
class StoreSink final : public ElementSink {
 public:
  explicit StoreSink(ElementStore& store) : store_(store) {}
  absl::Status Add(const Element& e) override {
    store_.Add(static_cast<ElementId>(store_.size()), e);
    return absl::OkStatus();
  }
  void BeginMesh(size_t vertices, size_t normals) override {
    vertex_.assign(vertices, ElementStore::kNoNormal);
    normal_.assign(normals, ElementStore::kNoNormal);
  }
  absl::Status AddMeshTriangle(const Element& e, const std::array<uint32_t, 3>& v,
                               const std::array<int32_t, 3>& n) override {
    std::array<uint32_t, 3> vi,
        ni{ElementStore::kNoNormal, ElementStore::kNoNormal, ElementStore::kNoNormal};
    for (int k = 0; k < 3; ++k) {
      uint32_t& to = vertex_[v[k]];
      if (to == ElementStore::kNoNormal) to = store_.AddVertex(e.v[k]);
      vi[k] = to;
      if (e.smooth) {
        uint32_t& nt = normal_[static_cast<size_t>(n[k])];
        if (nt == ElementStore::kNoNormal) nt = store_.AddNormal(e.n[k]);
        ni[k] = nt;
      }
    }
    store_.AddTriangle(static_cast<ElementId>(store_.size()), e.material, e.object, e.flip_normal,
                       vi, ni, e.has_uv ? &e.uv : nullptr);
    return absl::OkStatus();
  }

 private:
  ElementStore& store_;
  std::vector<uint32_t> vertex_, normal_;  // the mesh's index -> the store's
};

// Reads the objects one at a time, in file order: from the DOM, or as
// the parser streams them (GuardedDomParser), so that a scene of 1e6
// objects never exists as one JSON tree.
class ObjectsReader {
 public:
  // `keep_objects`: the scene's object list is kept (a whole parse); a
  // streamed one only counts them.
  ObjectsReader(const MeshResolver& resolve, Scene& s,
                const absl::flat_hash_map<std::string, MaterialId>& materials, ElementSink& sink,
                bool keep_objects)
      : resolve_(resolve), s_(s), materials_(materials), sink_(sink), keep_objects_(keep_objects) {}
  absl::Status Add(const Json& j, size_t i);
  absl::Status AddSphere(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                         ObjectInfo& obj);
  absl::Status AddBox(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                      ObjectInfo& obj);
  absl::Status AddTriangle(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                           ObjectInfo& obj);
  absl::Status AddMesh(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                       ObjectInfo& obj);
  absl::Status AddModel(const ObjectReader& r, const std::string& type, MaterialId fallback,
                        uint32_t object_index, ObjectInfo& obj);
  uint64_t elements() const { return elements_; }
  uint64_t degenerate_dropped() const { return degenerate_dropped_; }

 private:
  // Counts the next element, which ids must be able to name.
  absl::Status Count() {
    if (elements_ >= 0xFFFFFFF0u) return PathError("objects", "too many elements");
    ++elements_;
    return absl::OkStatus();
  }
  absl::Status Emit(const Element& e) {
    TR_RETURN_IF_ERROR(Count());
    return sink_.Add(e);
  }
  const MeshResolver& resolve_;
  Scene& s_;
  const absl::flat_hash_map<std::string, MaterialId>& materials_;
  ElementSink& sink_;
  const bool keep_objects_;
  absl::flat_hash_map<std::string, size_t> names_;
  // Each model file's textures, where they start in Scene::textures: the
  // same model placed again shares them (checked texel for texel).
  absl::flat_hash_map<std::string, uint32_t> model_textures_;
  uint64_t elements_ = 0, objects_ = 0, degenerate_dropped_ = 0;
};

// An object's one sphere.
absl::Status ObjectsReader::AddSphere(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                                      ObjectInfo& obj) {
  for (const char* k : {"center", "radius"}) TR_RETURN_IF_ERROR(r.Require(k));
  Element e;
  e.kind = ElementKind::kSphere;
  e.material = mat;
  e.object = object_index;
  TR_ASSIGN_OR_RETURN(e.v[0], r.Vector("center", {}));
  TR_ASSIGN_OR_RETURN(e.radius, r.Number("radius", 0));
  if (!(e.radius > 0)) return PathError(r.PathOf("radius"), "must be > 0");
  TR_RETURN_IF_ERROR(Emit(e));
  obj.count = 1;
  return absl::OkStatus();
}

// An object's one box.
absl::Status ObjectsReader::AddBox(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                                   ObjectInfo& obj) {
  for (const char* k : {"min", "max"}) TR_RETURN_IF_ERROR(r.Require(k));
  Element e;
  e.kind = ElementKind::kBox;
  e.material = mat;
  e.object = object_index;
  TR_ASSIGN_OR_RETURN(e.v[0], r.Vector("min", {}));
  TR_ASSIGN_OR_RETURN(e.v[1], r.Vector("max", {}));
  for (int a = 0; a < 3; ++a)
    if (!(e.v[0][a] < e.v[1][a]))
      return PathError(absl::StrCat(r.PathOf("min"), "[", a, "]"),
                       "min must be < max in every axis");
  TR_RETURN_IF_ERROR(Emit(e));
  obj.count = 1;
  return absl::OkStatus();
}

// An object's one triangle (none when degenerate).
absl::Status ObjectsReader::AddTriangle(const ObjectReader& r, MaterialId mat,
                                        uint32_t object_index, ObjectInfo& obj) {
  TR_RETURN_IF_ERROR(r.Require("vertices"));
  const Json& vs = r.Get("vertices");
  std::string vp = r.PathOf("vertices");
  if (!vs.is_array() || vs.size() != 3) return PathError(vp, "expected an array of 3 points");
  std::array<Vec3, 3> v, n;
  for (int k = 0; k < 3; ++k) {
    TR_ASSIGN_OR_RETURN(v[k], ObjectReader::VectorAt(vs[k], absl::StrCat(vp, "[", k, "]")));
  }
  bool smooth = r.Has("normals");
  if (smooth) {
    const Json& ns = r.Get("normals");
    std::string np = r.PathOf("normals");
    if (!ns.is_array() || ns.size() != 3) return PathError(np, "expected an array of 3 vectors");
    for (int k = 0; k < 3; ++k) {
      TR_ASSIGN_OR_RETURN(n[k], ObjectReader::VectorAt(ns[k], absl::StrCat(np, "[", k, "]")));
    }
  }
  if (auto e = TriangleElement(mat, object_index, v, smooth ? &n : nullptr, false)) {
    TR_RETURN_IF_ERROR(Emit(*e));
    ++obj.count;
  } else {
    ++obj.degenerate_dropped;
  }
  return absl::OkStatus();
}

// A mesh file's triangles, transformed, as they are read.
absl::Status ObjectsReader::AddMesh(const ObjectReader& r, MaterialId mat, uint32_t object_index,
                                    ObjectInfo& obj) {
  const MeshResolver& resolve = resolve_;
  TR_RETURN_IF_ERROR(r.Require("file"));
  TR_ASSIGN_OR_RETURN(std::string file, r.String("file", ""));
  TR_ASSIGN_OR_RETURN(glm::dmat4 xf, ReadTransform(r));
  absl::StatusOr<std::string> resolved = resolve(file);
  if (!resolved.ok())
    return absl::Status(resolved.status().code(),
                        absl::StrCat(r.PathOf("file"), ": ", resolved.status().message()));
  const std::filesystem::path full = *std::move(resolved);
  if (!std::filesystem::exists(full))
    return absl::NotFoundError(
        absl::StrCat(r.PathOf("file"), ": mesh file not found: ", full.string()));
  const glm::dmat3 lin(xf);
  const glm::dmat3 normal_xf = glm::transpose(glm::inverse(lin));
  const bool flip = glm::determinant(lin) < 0;
  // Each corner transformed in double, as the store shares it; the
  // mesh's triangles go on as they are read.
  bool first = true;
  absl::Status own;  // the sink's or the element count's, not the file's
  const absl::Status read = ReadMesh(
      full.string(),
      [&](const MeshVertices& verts, absl::Span<const MeshTriangle> tris) -> absl::Status {
        if (first) sink_.BeginMesh(verts.positions(), verts.normals());
        first = false;
        for (const MeshTriangle& t : tris) {
          std::array<Vec3, 3> p, nv;
          for (int k = 0; k < 3; ++k) p[k] = Vec3(xf * glm::dvec4(verts.position(t.v[k]), 1.0));
          if (t.has_normals())
            for (int k = 0; k < 3; ++k)
              nv[k] = normal_xf * verts.normal(static_cast<size_t>(t.n[k]));
          auto e = TriangleElement(mat, object_index, p, t.has_normals() ? &nv : nullptr, flip);
          if (!e) {
            ++obj.degenerate_dropped;
            continue;
          }
          own = Count();
          if (own.ok()) own = sink_.AddMeshTriangle(*e, t.v, t.n);
          if (!own.ok()) return own;
          ++obj.count;
        }
        return absl::OkStatus();
      });
  if (!own.ok()) return own;
  if (!read.ok())
    return absl::Status(read.code(), absl::StrCat(r.PathOf("file"), ": ", read.message()));
  return absl::OkStatus();
}

// A model's triangles (common/model_loader.h), each instance transformed
// by the object's transform after its own, with the model's materials
// added to the scene's after the file's own.
absl::Status ObjectsReader::AddModel(const ObjectReader& r, const std::string& type,
                                     MaterialId fallback, uint32_t object_index, ObjectInfo& obj) {
  TR_RETURN_IF_ERROR(r.Require("file"));
  TR_ASSIGN_OR_RETURN(std::string file, r.String("file", ""));
  const std::string lower = absl::AsciiStrToLower(file);
  if (type == "gltf" ? !(absl::EndsWith(lower, ".gltf") || absl::EndsWith(lower, ".glb"))
                     : !absl::EndsWith(lower, ".obj"))
    return PathError(r.PathOf("file"), type == "gltf" ? "a gltf object's file must be .gltf or .glb"
                                                      : "an obj object's file must be .obj");
  TR_ASSIGN_OR_RETURN(glm::dmat4 xf, ReadTransform(r));
  absl::StatusOr<std::string> resolved = resolve_(file);
  if (!resolved.ok())
    return absl::Status(resolved.status().code(),
                        absl::StrCat(r.PathOf("file"), ": ", resolved.status().message()));
  if (!std::filesystem::exists(*resolved))
    return absl::NotFoundError(
        absl::StrCat(r.PathOf("file"), ": model file not found: ", *resolved));
  const SideFileResolver side = [&](const std::string& uri) -> absl::StatusOr<std::string> {
    TR_ASSIGN_OR_RETURN(std::string name, SideFileName(file, uri));
    return resolve_(name);
  };
  absl::StatusOr<Model> model = LoadModel(*resolved, side);
  if (!model.ok())
    return absl::Status(model.status().code(),
                        absl::StrCat(r.PathOf("file"), ": ", model.status().message()));
  for (const std::string& d : model->dropped)
    s_.notes.push_back(absl::StrCat(r.PathOf("file"), " (", file, "): ", d));
  const MaterialId first_material = static_cast<MaterialId>(s_.materials.size());
  auto first_texture = static_cast<uint32_t>(s_.textures.size());
  bool shared = false;
  if (auto it = model_textures_.find(*resolved);
      it != model_textures_.end() && it->second + model->textures.size() <= s_.textures.size()) {
    shared = true;
    for (size_t k = 0; k < model->textures.size() && shared; ++k) {
      const Texture &a = *s_.textures[it->second + k], &b = *model->textures[k];
      shared = a.width == b.width && a.height == b.height && a.wrap_u == b.wrap_u &&
               a.wrap_v == b.wrap_v && a.texels == b.texels;
    }
    if (shared) first_texture = it->second;
  }
  if (!shared && !model->textures.empty()) model_textures_[*resolved] = first_texture;
  for (Material& m : model->materials) {
    m.name = absl::StrCat(file, "#", m.name);
    for (uint32_t* map : {&m.base_map, &m.emission_map})
      if (*map != kNoTexture) *map += first_texture;
    s_.materials.push_back(std::move(m));
  }
  if (!shared) {
    uint64_t texture_bytes = 0;
    for (const auto& t : s_.textures) texture_bytes += t->bytes();
    for (const auto& t : model->textures) texture_bytes += t->bytes();
    if (texture_bytes > kMaxSceneTextureBytes)
      return PathError(r.PathOf("file"), absl::StrCat("the scene's textures take more than ",
                                                      kMaxSceneTextureBytes, " bytes"));
    for (std::shared_ptr<const Texture>& t : model->textures) s_.textures.push_back(std::move(t));
  }
  for (const ModelInstance& inst : model->instances) {
    const ModelMesh& mesh = model->meshes[inst.mesh];
    const glm::dmat4 m = xf * inst.transform;
    const glm::dmat3 lin(m);
    const glm::dmat3 normal_xf = glm::transpose(glm::inverse(lin));
    const bool flip = glm::determinant(lin) < 0;
    sink_.BeginMesh(mesh.data.positions.size(), mesh.data.normals.size());
    for (size_t t = 0; t < mesh.data.triangles.size(); ++t) {
      const MeshTriangle& tri = mesh.data.triangles[t];
      std::array<Vec3, 3> p, nv;
      for (int k = 0; k < 3; ++k) p[k] = Vec3(m * glm::dvec4(mesh.data.positions[tri.v[k]], 1.0));
      if (tri.has_normals())
        for (int k = 0; k < 3; ++k)
          nv[k] = normal_xf * mesh.data.normals[static_cast<size_t>(tri.n[k])];
      const MaterialId mat =
          mesh.material[t] == kNoModelMaterial ? fallback : first_material + mesh.material[t];
      auto e = TriangleElement(mat, object_index, p, tri.has_normals() ? &nv : nullptr, flip);
      if (!e) {
        ++obj.degenerate_dropped;
        continue;
      }
      if (!mesh.uvs.empty()) {
        const std::array<TexCoord, 3>& uv = mesh.uvs[t];
        e->has_uv = !std::isnan(uv[0][0]) && !std::isnan(uv[1][0]) && !std::isnan(uv[2][0]);
        if (e->has_uv) e->uv = uv;
      }
      TR_RETURN_IF_ERROR(Count());
      TR_RETURN_IF_ERROR(sink_.AddMeshTriangle(*e, tri.v, tri.n));
      ++obj.count;
    }
  }
  return absl::OkStatus();
}

absl::Status ObjectsReader::Add(const Json& j, size_t i) {
  Scene& s = s_;
  const absl::flat_hash_map<std::string, MaterialId>& materials = materials_;
  absl::flat_hash_map<std::string, size_t>& names = names_;
  {
    std::string path = absl::StrCat("objects[", i, "]");
    if (!j.is_object()) return PathError(path, "expected an object");
    if (!j.contains("type")) return PathError(path + ".type", "required field missing");
    if (!j["type"].is_string()) return PathError(path + ".type", "expected a string");
    std::string type = j["type"].get<std::string>();
    std::vector<const char*> keys;
    if (type == "sphere")
      keys = {"type", "name", "material", "center", "radius"};
    else if (type == "triangle")
      keys = {"type", "name", "material", "vertices", "normals"};
    else if (type == "box")
      keys = {"type", "name", "material", "min", "max"};
    else if (type == "mesh" || type == "obj")
      keys = {"type", "name", "material", "file", "transform"};
    else if (type == "gltf")
      keys = {"type", "name", "file", "transform"};
    else
      return PathError(path + ".type",
                       absl::StrCat("unknown object type '", type,
                                    "' (sphere, triangle, box, mesh, gltf or obj)"));
    TR_ASSIGN_OR_RETURN(ObjectReader r, ObjectReader::Make(j, path, keys));

    ObjectInfo obj;

    obj.first = static_cast<ElementId>(elements_);
    TR_ASSIGN_OR_RETURN(std::string name, r.String("name", ""));
    if (!name.empty()) {
      auto [it, fresh] = names.emplace(name, i);
      if (!fresh)
        return PathError(
            r.PathOf("name"),
            absl::StrCat("name '", name, "' already used by objects[", it->second, "]"));
    }
    MaterialId mat = 0;
    if (r.Has("material")) {
      TR_ASSIGN_OR_RETURN(std::string mname, r.String("material", ""));
      auto it = materials.find(mname);
      if (it == materials.end())
        return PathError(r.PathOf("material"), absl::StrCat("no material named '", mname, "'"));
      mat = it->second;
    }
    const uint32_t object_index = static_cast<uint32_t>(objects_);

    if (type == "sphere") {
      TR_RETURN_IF_ERROR(AddSphere(r, mat, object_index, obj));
    } else if (type == "box") {
      TR_RETURN_IF_ERROR(AddBox(r, mat, object_index, obj));
    } else if (type == "triangle") {
      TR_RETURN_IF_ERROR(AddTriangle(r, mat, object_index, obj));
    } else if (type == "gltf" || type == "obj") {
      TR_RETURN_IF_ERROR(AddModel(r, type, mat, object_index, obj));
    } else {
      TR_RETURN_IF_ERROR(AddMesh(r, mat, object_index, obj));
    }
    ++objects_;
    degenerate_dropped_ += obj.degenerate_dropped;
    if (keep_objects_) {
      if (!name.empty()) s.object_names[static_cast<uint32_t>(s.objects.size())] = std::move(name);
      s.objects.push_back(obj);
    }
  }
  return absl::OkStatus();
}

absl::Status ReadObjects(const Json& root, ObjectsReader& reader) {
  if (!root.contains("objects")) return absl::OkStatus();
  const Json& objects = root["objects"];
  if (!objects.is_array()) return PathError("objects", "expected an array");
  for (size_t i = 0; i < objects.size(); ++i) TR_RETURN_IF_ERROR(reader.Add(objects[i], i));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Scene> ParseScene(const std::string& json_text, const std::string& base_dir) {
  return ParseScene(json_text, [&base_dir](const std::string& file) {
    return (std::filesystem::path(base_dir) / file).string();
  });
}

namespace {

// Collects objects[i].file of every object whose type is "mesh", reading
// the scene as a stream of SAX events: no DOM, so memory does not grow
// with the scene (a client uploading 1e6 spheres holds a few kilobytes).
class MeshFileLister : public nlohmann::json_sax<Json> {
 public:
  std::vector<MeshReference> references;
  bool null() override { return Value(); }
  bool boolean(bool) override { return Value(); }
  bool number_integer(number_integer_t) override { return Value(); }
  bool number_unsigned(number_unsigned_t) override { return Value(); }
  bool number_float(number_float_t, const string_t&) override { return Value(); }
  bool string(string_t& v) override {
    if (depth_ == 3 && in_objects_) {
      if (key_ == "type") {
        is_model_ = v == "gltf" || v == "obj";
        is_mesh_ = v == "mesh" || is_model_;
      }
      if (key_ == "file") file_ = v, has_file_ = true;
    }
    return Value();
  }
  bool binary(binary_t&) override { return Value(); }
  bool start_object(std::size_t) override {
    ++depth_;
    if (depth_ == 3 && in_objects_) is_mesh_ = is_model_ = false, has_file_ = false, file_.clear();
    key_.clear();
    return true;
  }
  bool key(string_t& k) override {
    key_ = k;
    if (depth_ == 1) top_key_ = k;
    return true;
  }
  bool end_object() override {
    if (depth_ == 3 && in_objects_) {
      if (is_mesh_ && has_file_)
        references.push_back({file_, absl::StrCat("objects[", object_, "].file"), is_model_});
      ++object_;
    }
    --depth_;
    return true;
  }
  bool start_array(std::size_t) override {
    ++depth_;
    if (depth_ == 3 && in_objects_) ++object_;  // an array where an object should be
    if (depth_ == 2 && top_key_ == "objects") in_objects_ = true, object_ = 0;
    return true;
  }
  bool end_array() override {
    if (depth_ == 2) in_objects_ = false;
    --depth_;
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const nlohmann::detail::exception&) override {
    return false;
  }

 private:
  bool Value() {
    if (depth_ == 2 && in_objects_) ++object_;  // a scalar where an object should be
    return true;
  }
  int depth_ = 0;  // 1 = the top object, 2 = the objects array, 3 = one object
  bool in_objects_ = false, is_mesh_ = false, is_model_ = false, has_file_ = false;
  size_t object_ = 0;  // the index of the object being read in "objects"
  std::string key_, top_key_, file_;
};

}  // namespace

absl::StatusOr<std::vector<MeshReference>> SceneMeshReferences(std::istream& json) {
  MeshFileLister lister;
  if (!Json::sax_parse(json, &lister)) return absl::InvalidArgumentError("scene: malformed JSON");
  return std::move(lister.references);
}

absl::StatusOr<std::vector<std::string>> SceneMeshFiles(std::istream& json) {
  TR_ASSIGN_OR_RETURN(std::vector<MeshReference> refs, SceneMeshReferences(json));
  std::vector<std::string> files;
  for (MeshReference& r : refs)
    if (!r.file.empty() && std::find(files.begin(), files.end(), r.file) == files.end())
      files.push_back(std::move(r.file));
  return files;
}

absl::StatusOr<std::vector<std::string>> SceneMeshFiles(const std::string& json_text) {
  std::istringstream in(json_text);
  return SceneMeshFiles(in);
}

namespace {

// `json` is a string or an input stream: nlohmann reads either.
// The scene's elements go to `sink`; the rest into `s`.
template <typename Input>
absl::StatusOr<StreamedScene> ParseSceneInto(Input&& json, const MeshResolver& resolve, Scene s,
                                             ElementSink& sink, bool keep_objects) {
  absl::flat_hash_map<std::string, MaterialId> materials;
  bool materials_read = false;
  ObjectsReader objects(resolve, s, materials, sink, keep_objects);
  Json root;
  GuardedDomParser guard(root);
  // Objects are read as they are parsed when the materials came before
  // them (as in every scene the project writes); else from the DOM. Each
  // error is the same either way; a file with several may report a
  // streamed object's before a later section's.
  guard.StreamObjects(
      [&]() -> absl::StatusOr<bool> {
        if (!root.is_object() || !root.contains("materials")) return false;
        TR_RETURN_IF_ERROR(ReadMaterials(root, s, materials));
        materials_read = true;
        return true;
      },
      [&](const Json& j, size_t i) { return objects.Add(j, i); });
  const bool parsed = Json::sax_parse(std::forward<Input>(json), &guard);
  if (!guard.stream_status().ok()) return guard.stream_status();
  if (!guard.error().empty()) return absl::InvalidArgumentError(guard.error());
  if (!parsed) {
    const std::string what =
        guard.parse_error_message().empty() ? "malformed JSON" : guard.parse_error_message();
    const std::string where = guard.Where();
    if (what.find("number overflow") != std::string::npos)
      return absl::InvalidArgumentError(absl::StrCat(where, ": number is not finite (", what, ")"));
    return absl::InvalidArgumentError(absl::StrCat(where, ": malformed JSON: ", what));
  }
  TR_ASSIGN_OR_RETURN(ObjectReader top, ObjectReader::Make(root, "",
                                                           {"image", "camera", "render",
                                                            "materials", "lights", "objects"}));
  TR_RETURN_IF_ERROR(top.Require("image"));
  TR_RETURN_IF_ERROR(top.Require("camera"));
  TR_RETURN_IF_ERROR(ReadImage(root, s));
  TR_RETURN_IF_ERROR(ReadCamera(root, s));
  TR_RETURN_IF_ERROR(ReadRender(root, s));
  if (!materials_read) TR_RETURN_IF_ERROR(ReadMaterials(root, s, materials));
  TR_RETURN_IF_ERROR(ReadLights(root, s));
  TR_RETURN_IF_ERROR(ReadObjects(root, objects));  // what was not streamed
  return StreamedScene{std::move(s), objects.elements(), objects.degenerate_dropped()};
}

template <typename Input>
absl::StatusOr<Scene> ParseSceneFrom(Input&& json, const MeshResolver& resolve) {
  ElementStore store;
  StoreSink sink(store);
  TR_ASSIGN_OR_RETURN(StreamedScene parsed,
                      ParseSceneInto(std::forward<Input>(json), resolve, Scene(), sink, true));
  parsed.scene.elements = std::move(store);
  parsed.scene.elements.ShrinkToFit();
  return std::move(parsed.scene);
}

}  // namespace

absl::StatusOr<Scene> ParseScene(const std::string& json_text, const MeshResolver& resolve) {
  return ParseSceneFrom(json_text, resolve);
}

absl::StatusOr<StreamedScene> StreamScene(std::istream& json, const MeshResolver& resolve,
                                          ElementSink& sink) {
  return ParseSceneInto(json, resolve, Scene(), sink, false);
}

absl::StatusOr<Scene> LoadSceneFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open scene file"));
  // Parsed from the stream: the file's text is never held whole.
  const std::string base_dir = std::filesystem::path(path).parent_path().string();
  auto scene = ParseSceneFrom(in, [&base_dir](const std::string& file) {
    return (std::filesystem::path(base_dir) / file).string();
  });
  // The JSON tree and the meshes as read are freed now; glibc keeps such
  // blocks for reuse, counted in the resident set, unless asked to give
  // them back.
  malloc_trim(0);
  if (!scene.ok())
    return absl::Status(scene.status().code(), absl::StrCat(path, ": ", scene.status().message()));
  return scene;
}

}  // namespace treeray
