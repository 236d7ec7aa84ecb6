#include "common/animation.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "common/transform.h"

namespace treeray {
namespace {

using Json = nlohmann::ordered_json;

absl::Status Error(const std::string& path, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", what));
}

absl::StatusOr<std::vector<double>> Numbers(const Json& v, size_t n, const std::string& path) {
  if (n == 1 && v.is_number()) return std::vector<double>{v.get<double>()};
  if (!v.is_array() || v.size() != n) return Error(path, absl::StrCat("expected ", n, " numbers"));
  std::vector<double> out;
  for (size_t i = 0; i < n; ++i) {
    if (!v[i].is_number() || !std::isfinite(v[i].get<double>()))
      return Error(absl::StrCat(path, "[", i, "]"), "expected a finite number");
    out.push_back(v[i].get<double>());
  }
  return out;
}

absl::StatusOr<int> Frame(const Json& key, int frames, const std::string& path) {
  if (!key.contains("frame") || !key["frame"].is_number_integer())
    return Error(path + ".frame", "expected an integer");
  const int f = key["frame"].get<int>();
  if (f < 0 || f >= frames)
    return Error(path + ".frame", absl::StrCat(f, " is not a frame of 0..", frames - 1));
  return f;
}

// Linear between the keys around `f`, held before the first and after the last.
template <typename Key, typename Get>
std::vector<double> Interpolate(const std::vector<Key>& keys, int f, Get get) {
  if (f <= keys.front().frame) return get(keys.front());
  if (f >= keys.back().frame) return get(keys.back());
  size_t i = 1;
  while (keys[i].frame < f) ++i;
  const Key& a = keys[i - 1];
  const Key& b = keys[i];
  const std::vector<double> va = get(a), vb = get(b);
  if (va.empty() || vb.empty()) return va.empty() ? vb : va;
  const double u = static_cast<double>(f - a.frame) / (b.frame - a.frame);
  std::vector<double> out(va.size());
  for (size_t k = 0; k < va.size(); ++k) out[k] = va[k] + u * (vb[k] - va[k]);
  return out;
}

Mat Rotation(int axis, double deg) {
  const double r = deg * M_PI / 180, c = std::cos(r), s = std::sin(r);
  if (axis == 0) return {1, 0, 0, 0, 0, c, -s, 0, 0, s, c, 0, 0, 0, 0, 1};
  if (axis == 1) return {c, 0, s, 0, 0, 1, 0, 0, -s, 0, c, 0, 0, 0, 0, 1};
  return {c, -s, 0, 0, s, c, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
}
// A rigid motion's inverse: the rotation transposed.
Mat RigidInverse(const Mat& m) {
  Mat inv = IdentityMat();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) inv[4 * r + c] = m[4 * c + r];
  for (int r = 0; r < 3; ++r)
    inv[4 * r + 3] = -(inv[4 * r] * m[3] + inv[4 * r + 1] * m[7] + inv[4 * r + 2] * m[11]);
  return inv;
}

struct PoseAt {
  std::vector<double> t, rot;
};
PoseAt PoseOf(const Animation::Track& track, int f) {
  if (f < 0) return {{0, 0, 0}, {0, 0, 0}};
  return {Interpolate(track.keys, f,
                      [](const Animation::Pose& p) {
                        return std::vector<double>(p.translate.begin(), p.translate.end());
                      }),
          Interpolate(track.keys, f, [](const Animation::Pose& p) {
            return std::vector<double>(p.rotate_deg.begin(), p.rotate_deg.end());
          })};
}
Mat Matrix(const PoseAt& p, const std::array<double, 3>& pivot) {
  // Turned about the pivot, then translated.
  return Multiply(TranslationMat(p.t[0] + pivot[0], p.t[1] + pivot[1], p.t[2] + pivot[2]),
                  Multiply(Rotation(2, p.rot[2]),
                           Multiply(Rotation(1, p.rot[1]),
                                    Multiply(Rotation(0, p.rot[0]),
                                             TranslationMat(-pivot[0], -pivot[1], -pivot[2])))));
}

}  // namespace

// One object's track: its pivot and keys, within `frames`.
absl::StatusOr<Animation::Track> ParseTrack(const Json& t, const std::string& path, int frames) {
  if (!t.is_object()) return Error(path, "expected an object with keys");
  Animation::Track track;
  for (auto k = t.begin(); k != t.end(); ++k)
    if (k.key() != "pivot" && k.key() != "keys")
      return Error(path + "." + k.key(), "unknown key (pivot or keys)");
  if (t.contains("pivot")) {
    auto p = Numbers(t["pivot"], 3, path + ".pivot");
    if (!p.ok()) return p.status();
    track.pivot = {(*p)[0], (*p)[1], (*p)[2]};
  }
  if (!t.contains("keys") || !t["keys"].is_array() || t["keys"].empty())
    return Error(path + ".keys", "expected a non-empty array");
  for (size_t i = 0; i < t["keys"].size(); ++i) {
    const Json& k = t["keys"][i];
    const std::string kp = absl::StrCat(path, ".keys[", i, "]");
    if (!k.is_object()) return Error(kp, "expected an object");
    for (auto f = k.begin(); f != k.end(); ++f)
      if (f.key() != "frame" && f.key() != "translate" && f.key() != "rotate_deg")
        return Error(kp + "." + f.key(), "unknown key (frame, translate or rotate_deg)");
    Animation::Pose pose;
    auto frame = Frame(k, frames, kp);
    if (!frame.ok()) return frame.status();
    pose.frame = *frame;
    if (!track.keys.empty() && pose.frame <= track.keys.back().frame)
      return Error(kp + ".frame", "keys must come in ascending frames");
    if (k.contains("translate")) {
      auto v = Numbers(k["translate"], 3, kp + ".translate");
      if (!v.ok()) return v.status();
      pose.translate = {(*v)[0], (*v)[1], (*v)[2]};
    }
    if (k.contains("rotate_deg")) {
      auto v = Numbers(k["rotate_deg"], 3, kp + ".rotate_deg");
      if (!v.ok()) return v.status();
      pose.rotate_deg = {(*v)[0], (*v)[1], (*v)[2]};
    }
    track.keys.push_back(pose);
  }
  return track;
}

// The camera's keys, within `frames`.
absl::StatusOr<std::vector<Animation::CameraKey>> ParseCameraKeys(const Json& c, int frames) {
  std::vector<Animation::CameraKey> camera;
  if (!c.is_object() || !c.contains("keys") || !c["keys"].is_array() || c["keys"].empty())
    return Error("camera", "expected {\"keys\": [...]}");
  for (auto k = c.begin(); k != c.end(); ++k)
    if (k.key() != "keys") return Error("camera." + k.key(), "unknown key (keys)");
  for (size_t i = 0; i < c["keys"].size(); ++i) {
    const Json& k = c["keys"][i];
    const std::string kp = absl::StrCat("camera.keys[", i, "]");
    if (!k.is_object()) return Error(kp, "expected an object");
    Animation::CameraKey key;
    auto frame = Frame(k, frames, kp);
    if (!frame.ok()) return frame.status();
    key.frame = *frame;
    if (!camera.empty() && key.frame <= camera.back().frame)
      return Error(kp + ".frame", "keys must come in ascending frames");
    for (auto f = k.begin(); f != k.end(); ++f) {
      if (f.key() == "frame") continue;
      const size_t n = f.key() == "vfov_deg" ? 1 : 3;
      if (f.key() != "position" && f.key() != "look_at" && f.key() != "up" && f.key() != "vfov_deg")
        return Error(kp + "." + f.key(), "unknown key (frame, position, look_at, up or vfov_deg)");
      auto v = Numbers(f.value(), n, kp + "." + f.key());
      if (!v.ok()) return v.status();
      key.values[f.key()] = *v;
    }
    camera.push_back(std::move(key));
  }
  return camera;
}

absl::StatusOr<Animation> ParseAnimation(const std::string& text) {
  const Json j = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object())
    return Error("animation", "malformed JSON (expected an object)");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (it.key() != "frames" && it.key() != "objects" && it.key() != "camera")
      return Error(it.key(), "unknown key (frames, objects or camera)");
  Animation a;
  if (!j.contains("frames") || !j["frames"].is_number_integer() || j["frames"].get<int64_t>() < 1 ||
      j["frames"].get<int64_t>() > 1000000)
    return Error("frames", "expected an integer 1..1000000");
  a.frames = j["frames"].get<int>();
  if (j.contains("objects")) {
    if (!j["objects"].is_object()) return Error("objects", "expected an object of name -> track");
    for (auto it = j["objects"].begin(); it != j["objects"].end(); ++it) {
      auto track = ParseTrack(it.value(), "objects." + it.key(), a.frames);
      if (!track.ok()) return track.status();
      a.objects[it.key()] = *std::move(track);
    }
  }
  if (j.contains("camera")) {
    auto camera = ParseCameraKeys(j["camera"], a.frames);
    if (!camera.ok()) return camera.status();
    a.camera = *std::move(camera);
  }
  return a;
}

std::string FrameEdits(const Animation& a, int frame, const std::string& camera_json) {
  Json ops = Json::array();
  for (const auto& [name, track] : a.objects) {
    const PoseAt now = PoseOf(track, frame), before = PoseOf(track, frame - 1);
    if (now.t == before.t && now.rot == before.rot) continue;
    Json op = {{"op", "move"}, {"name", name}};
    if (now.rot == before.rot && now.rot == std::vector<double>{0, 0, 0}) {
      op["translate"] = {now.t[0] - before.t[0], now.t[1] - before.t[1], now.t[2] - before.t[2]};
    } else {
      const Mat m = Multiply(Matrix(now, track.pivot), RigidInverse(Matrix(before, track.pivot)));
      Json t = Json::array();
      for (int i = 0; i < 12; ++i) t.push_back(m[i]);
      for (double x : {0.0, 0.0, 0.0, 1.0}) t.push_back(x);
      op["transform"] = t;
    }
    ops.push_back(op);
  }
  if (!a.camera.empty()) {
    Json cam = Json::parse(camera_json, nullptr, false);
    if (!cam.is_object()) cam = Json::object();
    bool moved = frame == 0;
    for (const char* key : {"position", "look_at", "up", "vfov_deg"}) {
      auto get = [key](const Animation::CameraKey& k) {
        auto it = k.values.find(key);
        return it == k.values.end() ? std::vector<double>() : it->second;
      };
      const std::vector<double> v = Interpolate(a.camera, frame, get);
      if (v.empty()) continue;
      if (frame > 0 && Interpolate(a.camera, frame - 1, get) != v) moved = true;
      cam[key] = v.size() == 1 ? Json(v[0]) : Json(v);
    }
    if (moved) ops.push_back({{"op", "camera"}, {"camera", cam}});
  }
  return Json{{"edits", ops}}.dump();
}

}  // namespace treeray
