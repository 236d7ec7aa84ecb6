#include "common/scene_edits.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/status_macros.h"
#include "common/transform.h"

namespace treeray {
namespace {

// Ordered, so that the edited file keeps its keys and its objects where
// they were (element ids follow the objects' order).
using Json = nlohmann::ordered_json;

absl::Status Error(const std::string& path, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", what));
}

absl::StatusOr<std::array<double, 3>> Numbers3(const Json& v, const std::string& path) {
  if (!v.is_array() || v.size() != 3) return Error(path, "expected 3 numbers");
  std::array<double, 3> out{};
  for (int i = 0; i < 3; ++i) {
    if (!v[i].is_number() || !std::isfinite(v[i].get<double>()))
      return Error(absl::StrCat(path, "[", i, "]"), "expected a finite number");
    out[i] = v[i].get<double>();
  }
  return out;
}

absl::StatusOr<Mat> Matrix(const Json& v, const std::string& path) {
  if (!v.is_array() || v.size() != 16)
    return Error(path, "expected 16 numbers (a row-major 4x4 matrix)");
  Mat m{};
  for (int i = 0; i < 16; ++i) {
    if (!v[i].is_number() || !std::isfinite(v[i].get<double>()))
      return Error(absl::StrCat(path, "[", i, "]"), "expected a finite number");
    m[i] = v[i].get<double>();
  }
  if (m[12] != 0 || m[13] != 0 || m[14] != 0 || m[15] != 1)
    return Error(path, "the last row must be [0, 0, 0, 1]");
  const double det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                     m[2] * (m[4] * m[9] - m[5] * m[8]);
  if (!(std::abs(det) > 0) || !std::isfinite(det))
    return Error(path, "the matrix is singular (determinant 0)");
  return m;
}

std::array<double, 3> Point(const Mat& m, const std::array<double, 3>& p) {
  return {m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3],
          m[4] * p[0] + m[5] * p[1] + m[6] * p[2] + m[7],
          m[8] * p[0] + m[9] * p[1] + m[10] * p[2] + m[11]};
}

// A normal under m: by the inverse transpose of its linear part (the
// cofactor matrix, which differs from it by the determinant: the loader
// normalises normals after any transform).
std::array<double, 3> Normal(const Mat& m, const std::array<double, 3>& n) {
  const double a = m[0], b = m[1], c = m[2], d = m[4], e = m[5], f = m[6], g = m[8], h = m[9],
               i = m[10];
  const double cof[9] = {e * i - f * h,    -(d * i - f * g), d * h - e * g,
                         -(b * i - c * h), a * i - c * g,    -(a * h - b * g),
                         b * f - c * e,    -(a * f - c * d), a * e - b * d};
  return {cof[0] * n[0] + cof[1] * n[1] + cof[2] * n[2],
          cof[3] * n[0] + cof[4] * n[1] + cof[5] * n[2],
          cof[6] * n[0] + cof[7] * n[1] + cof[8] * n[2]};
}

Json ToJson(const std::array<double, 3>& p) { return Json::array({p[0], p[1], p[2]}); }

// The uniform scale of m's linear part when it is a rotation times that
// scale (columns orthogonal and of one length, to a relative 1e-9), else 0.
double SimilarityScale(const Mat& m) {
  double col[3][3];
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) col[c][r] = m[4 * r + c];
  auto dot = [&](int x, int y) {
    return col[x][0] * col[y][0] + col[x][1] * col[y][1] + col[x][2] * col[y][2];
  };
  const double s2 = dot(0, 0);
  const double tol = 1e-9 * s2;
  if (std::abs(dot(1, 1) - s2) > tol || std::abs(dot(2, 2) - s2) > tol ||
      std::abs(dot(0, 1)) > tol || std::abs(dot(0, 2)) > tol || std::abs(dot(1, 2)) > tol)
    return 0;
  return std::sqrt(s2);
}

// The object moved by m, or why its kind cannot take m.
absl::StatusOr<Json> Moved(const Json& object, const Mat& m, const std::string& path) {
  Json out = object;
  const std::string type = object.value("type", "");
  if (type == "sphere") {
    const double s = SimilarityScale(m);
    if (s == 0)
      return Error(path, "a sphere moves only by translation, rotation and uniform scale");
    TR_ASSIGN_OR_RETURN(auto c,
                        Numbers3(object.value("center", Json()), path + " (the object's center)"));
    if (!object.contains("radius") || !object["radius"].is_number())
      return Error(path, "the object has no numeric radius");
    out["center"] = ToJson(Point(m, c));
    out["radius"] = object["radius"].get<double>() * s;
  } else if (type == "box") {
    if (m[1] != 0 || m[2] != 0 || m[4] != 0 || m[6] != 0 || m[8] != 0 || m[9] != 0 || !(m[0] > 0) ||
        !(m[5] > 0) || !(m[10] > 0))
      return Error(path,
                   "an axis-aligned box moves only by translation and positive scale per axis");
    TR_ASSIGN_OR_RETURN(auto lo,
                        Numbers3(object.value("min", Json()), path + " (the object's min)"));
    TR_ASSIGN_OR_RETURN(auto hi,
                        Numbers3(object.value("max", Json()), path + " (the object's max)"));
    out["min"] = ToJson(Point(m, lo));
    out["max"] = ToJson(Point(m, hi));
  } else if (type == "triangle") {
    const Json& v = object.value("vertices", Json());
    if (!v.is_array() || v.size() != 3) return Error(path, "the object has no three vertices");
    for (int i = 0; i < 3; ++i) {
      TR_ASSIGN_OR_RETURN(auto p,
                          Numbers3(v[i], absl::StrCat(path, " (the object's vertices[", i, "])")));
      out["vertices"][i] = ToJson(Point(m, p));
    }
    if (object.contains("normals")) {
      const Json& n = object["normals"];
      if (!n.is_array() || n.size() != 3)
        return Error(path, "the object's normals are not three vectors");
      for (int i = 0; i < 3; ++i) {
        TR_ASSIGN_OR_RETURN(auto q,
                            Numbers3(n[i], absl::StrCat(path, " (the object's normals[", i, "])")));
        out["normals"][i] = ToJson(Normal(m, q));
      }
    }
  } else if (type == "mesh") {
    Mat old = IdentityMat();
    if (object.contains("transform")) {
      TR_ASSIGN_OR_RETURN(old, Matrix(object["transform"], path + " (the object's transform)"));
    }
    const Mat t = Multiply(m, old);
    Json a = Json::array();
    for (double x : t) a.push_back(x);
    out["transform"] = a;
  } else {
    return Error(path, absl::StrCat("an object of type \"", type, "\" cannot be moved"));
  }
  return out;
}

absl::Status OnlyKeys(const Json& op, std::initializer_list<const char*> keys,
                      const std::string& path) {
  for (auto it = op.begin(); it != op.end(); ++it) {
    bool known = false;
    for (const char* k : keys) known = known || it.key() == k;
    if (!known) return Error(absl::StrCat(path, ".", it.key()), "unknown key for this operation");
  }
  return absl::OkStatus();
}

// A glTF or OBJ model object: it brings materials of its own.
bool IsModel(const Json& object) {
  if (!object.is_object() || !object.contains("type") || !object["type"].is_string()) return false;
  const std::string type = object["type"].get<std::string>();
  return type == "gltf" || type == "obj";
}

class Editor {
 public:
  Editor(Json scene, const MeshResolver& resolve) : scene_(std::move(scene)), resolve_(resolve) {
    if (!scene_.contains("objects")) scene_["objects"] = Json::array();
    for (size_t i = 0; i < objects().size(); ++i) origin_.push_back(static_cast<int>(i));
    reshaped_.assign(origin_.size(), false);
  }

  absl::Status Apply(const Json& op, const std::string& path) {
    if (!op.is_object()) return Error(path, "expected an object");
    if (!op.contains("op") || !op["op"].is_string())
      return Error(path + ".op", "expected a string");
    const std::string kind = op["op"].get<std::string>();
    if (kind == "insert") return Insert(op, path);
    if (kind == "remove") return Remove(op, path);
    if (kind == "move") return Move(op, path);
    if (kind == "camera" || kind == "lights") return Replace(op, kind, path);
    return Error(path + ".op", absl::StrCat("unknown operation \"", kind,
                                            "\" (insert, remove, move, camera or lights)"));
  }

  Json& scene() { return scene_; }
  int objects_changed() const { return changed_; }
  const std::vector<int>& origin() const { return origin_; }
  const std::vector<bool>& reshaped() const { return reshaped_; }
  bool camera_changed() const { return camera_changed_; }
  bool lights_changed() const { return lights_changed_; }

 private:
  Json& objects() { return scene_["objects"]; }

  // Object index by name, made again after a removal shifts them.
  const std::map<std::string, size_t>& Names() {
    if (names_stale_) {
      names_.clear();
      for (size_t i = 0; i < objects().size(); ++i) {
        const Json& o = objects()[i];
        if (o.is_object() && o.contains("name") && o["name"].is_string())
          names_[o["name"].get<std::string>()] = i;
      }
      names_stale_ = false;
    }
    return names_;
  }

  absl::StatusOr<size_t> Find(const Json& op, const std::string& path) {
    if (!op.contains("name") || !op["name"].is_string())
      return Error(path + ".name", "expected a string");
    const std::string name = op["name"].get<std::string>();
    const auto& names = Names();
    auto it = names.find(name);
    if (it == names.end())
      return Error(path + ".name", absl::StrCat("no object is named \"", name, "\""));
    return it->second;
  }

  // Loads the scene's settings and materials with `objects` alone, so that
  // what an operation brings is checked by the scene format's own rules;
  // the loader's paths (objects[i]..., camera..., lights[j]...) are given
  // under `path`, or `rename` for the probe's objects[0].
  absl::Status Probe(Json probe_objects, const std::string& path, const std::string& rename = "") {
    Json probe = Json::object();
    for (auto it = scene_.begin(); it != scene_.end(); ++it)
      if (it.key() != "objects") probe[it.key()] = it.value();
    probe["objects"] = std::move(probe_objects);
    auto parsed = ParseScene(probe.dump(), resolve_);
    if (parsed.ok()) return absl::OkStatus();
    std::string message(parsed.status().message());
    if (!rename.empty() && absl::StartsWith(message, "objects[0]"))
      message = rename + message.substr(std::string("objects[0]").size());
    else if (absl::StartsWith(message, "objects[") || absl::StartsWith(message, "camera") ||
             absl::StartsWith(message, "lights"))
      message = absl::StrCat(path, ".", message);
    else
      message = absl::StrCat(path, ": ", message);  // a mesh file's own error names the file
    return absl::Status(parsed.status().code(), message);
  }

  absl::Status Insert(const Json& op, const std::string& path) {
    TR_RETURN_IF_ERROR(OnlyKeys(op, {"op", "objects"}, path));
    if (!op.contains("objects") || !op["objects"].is_array() || op["objects"].empty())
      return Error(path + ".objects", "expected a non-empty array of objects");
    const Json& add = op["objects"];
    for (size_t i = 0; i < add.size(); ++i)
      if (IsModel(add[i]))
        return Error(absl::StrCat(path, ".objects[", i, "].type"),
                     "a gltf or obj model cannot be inserted by an edit yet (its materials "
                     "would shift the ids of every model after it)");
    TR_RETURN_IF_ERROR(Probe(add, path));
    const auto& names = Names();
    for (size_t i = 0; i < add.size(); ++i)
      if (add[i].contains("name") && add[i]["name"].is_string()) {
        const std::string name = add[i]["name"].get<std::string>();
        if (names.count(name))
          return Error(
              absl::StrCat(path, ".objects[", i, "].name"),
              absl::StrCat("\"", name, "\" is already the name of an object of the scene"));
      }
    for (const Json& o : add) {
      objects().push_back(o);
      origin_.push_back(-1);
      reshaped_.push_back(true);
    }
    names_stale_ = true;
    changed_ += static_cast<int>(add.size());
    return absl::OkStatus();
  }

  absl::Status Remove(const Json& op, const std::string& path) {
    TR_RETURN_IF_ERROR(OnlyKeys(op, {"op", "name"}, path));
    TR_ASSIGN_OR_RETURN(const size_t at, Find(op, path));
    if (IsModel(objects()[at]))
      return Error(path + ".name",
                   "a gltf or obj model cannot be removed by an edit yet (its "
                   "materials would shift the ids of every model after it)");
    objects().erase(objects().begin() + static_cast<std::ptrdiff_t>(at));
    origin_.erase(origin_.begin() + static_cast<std::ptrdiff_t>(at));
    reshaped_.erase(reshaped_.begin() + static_cast<std::ptrdiff_t>(at));
    names_stale_ = true;
    ++changed_;
    return absl::OkStatus();
  }

  absl::Status Move(const Json& op, const std::string& path) {
    TR_RETURN_IF_ERROR(OnlyKeys(op, {"op", "name", "translate", "transform"}, path));
    TR_ASSIGN_OR_RETURN(const size_t at, Find(op, path));
    const bool by_t = op.contains("translate"), by_m = op.contains("transform");
    if (by_t == by_m) return Error(path, "give exactly one of \"translate\" and \"transform\"");
    Mat m{};
    if (by_t) {
      TR_ASSIGN_OR_RETURN(auto t, Numbers3(op["translate"], path + ".translate"));
      m = TranslationMat(t[0], t[1], t[2]);
    } else {
      TR_ASSIGN_OR_RETURN(m, Matrix(op["transform"], path + ".transform"));
    }
    const std::string field = path + (by_t ? ".translate" : ".transform");
    TR_ASSIGN_OR_RETURN(Json moved, Moved(objects()[at], m, field));
    TR_RETURN_IF_ERROR(
        Probe(Json::array({moved}), path,
              absl::StrCat(field, ": the moved object \"", op["name"].get<std::string>(), "\"")));
    objects()[at] = std::move(moved);
    reshaped_[at] = true;
    ++changed_;
    return absl::OkStatus();
  }

  absl::Status Replace(const Json& op, const std::string& key, const std::string& path) {
    TR_RETURN_IF_ERROR(OnlyKeys(op, {"op", key.c_str()}, path));
    if (!op.contains(key)) return Error(path + "." + key, "missing");
    const bool had = scene_.contains(key);
    Json before = had ? scene_[key] : Json();
    scene_[key] = op[key];
    absl::Status st = Probe(Json::array(), path);
    if (st.ok()) (key == "camera" ? camera_changed_ : lights_changed_) = true;
    if (!st.ok()) {
      if (had)
        scene_[key] = std::move(before);
      else
        scene_.erase(key);
    }
    return st;
  }

  Json scene_;
  const MeshResolver& resolve_;
  std::map<std::string, size_t> names_;
  bool names_stale_ = true;
  int changed_ = 0;
  std::vector<int> origin_;     // per object now: its index before, -1 = inserted
  std::vector<bool> reshaped_;  // per object now: inserted or moved
  bool camera_changed_ = false, lights_changed_ = false;
};

}  // namespace

absl::StatusOr<std::vector<std::string>> EditMeshFiles(const std::string& edits_json) {
  const Json edits = Json::parse(edits_json, nullptr, /*allow_exceptions=*/false);
  if (edits.is_discarded() || !edits.is_object())
    return Error("edits", "malformed JSON (expected {\"edits\": [...]})");
  std::vector<std::string> out;
  if (!edits.contains("edits") || !edits["edits"].is_array())
    return out;  // ApplyEdits names what is wrong
  for (const Json& op : edits["edits"]) {
    if (!op.is_object() || op.value("op", "") != "insert" || !op.contains("objects") ||
        !op["objects"].is_array())
      continue;
    for (const Json& o : op["objects"])
      if (o.is_object() && o.value("type", "") == "mesh" && o.contains("file") &&
          o["file"].is_string()) {
        const std::string f = o["file"].get<std::string>();
        if (std::find(out.begin(), out.end(), f) == out.end()) out.push_back(f);
      }
  }
  return out;
}

absl::StatusOr<EditedScene> ApplyEdits(const std::string& scene_json, const std::string& edits_json,
                                       const MeshResolver& resolve) {
  Json scene = Json::parse(scene_json, nullptr, /*allow_exceptions=*/false);
  if (scene.is_discarded() || !scene.is_object()) return Error("scene", "malformed JSON");
  Json edits = Json::parse(edits_json, nullptr, /*allow_exceptions=*/false);
  if (edits.is_discarded() || !edits.is_object())
    return Error("edits", "malformed JSON (expected {\"edits\": [...]})");
  TR_RETURN_IF_ERROR(OnlyKeys(edits, {"edits"}, "edits file"));
  if (!edits.contains("edits") || !edits["edits"].is_array())
    return Error("edits", "expected an array of operations");
  // Every operation works on the editor's copy: the first error drops it.
  Editor editor(std::move(scene), resolve);
  const Json& ops = edits["edits"];
  for (size_t k = 0; k < ops.size(); ++k)
    TR_RETURN_IF_ERROR(editor.Apply(ops[k], absl::StrCat("edits[", k, "]")));
  EditedScene out;
  out.json = editor.scene().dump(1);
  out.operations = static_cast<int>(ops.size());
  out.objects_changed = editor.objects_changed();
  out.origin = editor.origin();
  out.reshaped = editor.reshaped();
  out.camera_changed = editor.camera_changed();
  out.lights_changed = editor.lights_changed();
  return out;
}

}  // namespace treeray
