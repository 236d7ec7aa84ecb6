#include "tests/testing/edit_sequences.h"

#include <cmath>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "common/scene_edits.h"
#include "tests/testing/test_support.h"

namespace treeray::testing {
namespace {

using Json = nlohmann::ordered_json;

Json RotationY(double deg, double tx, double ty, double tz) {
  const double r = deg * M_PI / 180, c = std::cos(r), s = std::sin(r);
  return Json::array({c, 0, s, tx, 0, 1, 0, ty, -s, 0, c, tz, 0, 0, 0, 1});
}

}  // namespace

EditSequence::EditSequence(uint32_t seed, int spheres, bool camera_ops, std::string mesh_file)
    : rng_(seed),
      camera_ops_(camera_ops),
      mesh_file_(mesh_file.empty() ? ScenePath("meshes/CornellBox-Original.obj")
                                   : std::move(mesh_file)) {
  Json scene = {
      {"image", {{"width", 64}, {"height", 48}}},
      {"camera",
       {{"position", {0.5, 2.5, 9}}, {"look_at", {0, 1, 0}}, {"up", {0, 1, 0}}, {"vfov_deg", 45}}},
      {"render", {{"spp", 1}, {"max_depth", 3}}},
      {"materials",
       {{"white", {{"diffuse", {0.7, 0.7, 0.7}}}},
        {"red", {{"diffuse", {0.8, 0.2, 0.2}}, {"specular", {0.5, 0.5, 0.5}}, {"shininess", 40}}},
        {"mirror", {{"diffuse", {0.05, 0.05, 0.05}}, {"reflect", {0.9, 0.9, 0.9}}}},
        {"glass",
         {{"diffuse", {0, 0, 0}}, {"transmit", {1, 1, 1}}, {"ior", 1.5}, {"fresnel", true}}}}},
      {"lights",
       {{{"type", "point"}, {"position", {2, 6, 4}}, {"color", {30, 30, 30}}},
        {{"type", "directional"}, {"direction", {-0.3, -1, -0.2}}, {"color", {0.4, 0.4, 0.4}}}}},
      {"objects", Json::array()}};
  Json& objects = scene["objects"];
  objects.push_back({{"type", "triangle"},
                     {"name", "floor_a"},
                     {"material", "white"},
                     {"vertices", {{-8, 0, -8}, {8, 0, -8}, {8, 0, 8}}}});
  objects.push_back({{"type", "triangle"},
                     {"name", "floor_b"},
                     {"material", "white"},
                     {"vertices", {{-8, 0, -8}, {8, 0, 8}, {-8, 0, 8}}}});
  for (int i = 0; i < spheres; ++i) {
    std::string type;
    objects.push_back(Json::parse(RandomObject(absl::StrCat("s", i), &type)));
  }
  for (int i = 0; i < 4; ++i) {
    std::string type;
    Json o = Json::parse(RandomObject(absl::StrCat("o", i), &type));
    objects.push_back(o);
  }
  objects.push_back({{"type", "mesh"},
                     {"name", "box_mesh"},
                     {"material", "red"},
                     {"file", mesh_file_},
                     {"transform", RotationY(20, -1.5, 0, -1)}});
  for (const Json& o : objects) live_[o["name"].get<std::string>()] = o["type"].get<std::string>();
  live_.erase("floor_a");  // the floor stays
  live_.erase("floor_b");
  scene_ = scene.dump();
}

std::string EditSequence::RandomObject(const std::string& name, std::string* type) {
  std::uniform_real_distribution<double> u(0, 1);
  const char* materials[] = {"white", "red", "mirror", "glass"};
  const std::string material = materials[static_cast<int>(u(rng_) * 4) % 4];
  const double x = -3 + 6 * u(rng_), y = 0.3 + 2.5 * u(rng_), z = -3 + 6 * u(rng_);
  const double kind = u(rng_);
  Json o;
  if (kind < 0.6) {
    *type = "sphere";
    o = {{"type", "sphere"},
         {"name", name},
         {"material", material},
         {"center", {x, y, z}},
         {"radius", 0.15 + 0.35 * u(rng_)}};
  } else if (kind < 0.8) {
    *type = "box";
    const double s = 0.2 + 0.4 * u(rng_);
    o = {{"type", "box"},
         {"name", name},
         {"material", material},
         {"min", {x - s, y - s, z - s}},
         {"max", {x + s, y + s, z + 0.5 * s}}};
  } else {
    *type = "triangle";
    o = {{"type", "triangle"},
         {"name", name},
         {"material", material},
         {"vertices",
          {{x, y, z},
           {x + 0.6 * u(rng_) + 0.1, y, z},
           {x, y + 0.6 * u(rng_) + 0.1, z + 0.3 * u(rng_)}}}};
  }
  return o.dump();
}

std::string EditSequence::Next(int max_ops) {
  std::uniform_real_distribution<double> u(0, 1);
  std::uniform_int_distribution<int> count(1, max_ops);
  Json ops = Json::array();
  std::map<std::string, std::string> live = live_;
  auto pick = [&]() {
    auto it = live.begin();
    std::advance(it, static_cast<long>(u(rng_) * live.size()) % static_cast<long>(live.size()));
    return it->first;
  };
  const int n = count(rng_);
  for (int k = 0; k < n; ++k) {
    const double r = u(rng_);
    if (r < 0.45 && !live.empty()) {
      const std::string name = pick();
      const std::string& type = live[name];
      Json op = {{"op", "move"}, {"name", name}};
      const double dx = u(rng_) - 0.5, dy = 0.4 * (u(rng_) - 0.5), dz = u(rng_) - 0.5;
      if (u(rng_) < 0.5) {
        op["translate"] = {dx, dy, dz};
      } else if (type == "box") {
        const double sx = 0.8 + 0.4 * u(rng_), sy = 0.8 + 0.4 * u(rng_), sz = 0.8 + 0.4 * u(rng_);
        op["transform"] = {sx, 0, 0, dx, 0, sy, 0, dy, 0, 0, sz, dz, 0, 0, 0, 1};
      } else {
        op["transform"] = RotationY(360 * u(rng_), dx, dy, dz);
      }
      ops.push_back(op);
    } else if (r < 0.62 && live.size() > 6) {
      const std::string name = pick();
      ops.push_back({{"op", "remove"}, {"name", name}});
      live.erase(name);
    } else if (r < 0.9) {
      Json objects = Json::array();
      const int m = 1 + static_cast<int>(u(rng_) * 3);
      for (int i = 0; i < m; ++i) {
        const std::string name = absl::StrCat("n", next_name_++);
        std::string type;
        if (u(rng_) < 0.04) {
          type = "mesh";
          objects.push_back(
              {{"type", "mesh"},
               {"name", name},
               {"material", "white"},
               {"file", mesh_file_},
               {"transform", RotationY(360 * u(rng_), 4 * u(rng_) - 2, 0, 4 * u(rng_) - 2)}});
        } else {
          objects.push_back(Json::parse(RandomObject(name, &type)));
        }
        live[name] = type;
      }
      ops.push_back({{"op", "insert"}, {"objects", objects}});
    } else if (r < 0.95 || !camera_ops_) {
      ops.push_back({{"op", "lights"},
                     {"lights",
                      {{{"type", "point"},
                        {"position", {4 * u(rng_) - 2, 5 + u(rng_), 4 * u(rng_)}},
                        {"color", {30, 30, 30}}}}}});
    } else {
      ops.push_back({{"op", "camera"},
                     {"camera",
                      {{"position", {2 * u(rng_) - 1, 2 + u(rng_), 8 + u(rng_)}},
                       {"look_at", {0, 1, 0}},
                       {"up", {0, 1, 0}},
                       {"vfov_deg", 45}}}});
    }
  }
  const std::string edits = Json{{"edits", ops}}.dump();
  // A relative mesh name is the project's scene folder's (as linked beside
  // a scene written for a coordinator).
  auto edited = ApplyEdits(scene_, edits, [](const std::string& f) {
    return !f.empty() && f[0] == '/' ? f : ScenePath(f);
  });
  if (!edited.ok()) {
    // The generator makes only good edits: a failure is the test's own bug.
    std::fprintf(stderr, "EditSequence: %s\n%s\n", std::string(edited.status().message()).c_str(),
                 edits.c_str());
    std::abort();
  }
  scene_ = edited->json;
  live_ = std::move(live);
  operations_ += n;
  return edits;
}

}  // namespace treeray::testing
