#include "tests/bench/model_load.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/model_loader.h"
#include "common/scene_loader.h"

namespace treeray {
namespace {

// A scene of one object, `type` with `file` (absolute).
std::string OneObjectScene(const std::string& type, const std::string& file) {
  return absl::StrCat(
      R"({"image": {"width": 8, "height": 8}, "camera": {"position": [0, 0, 10], "look_at": [0, 0, 0], "vfov_deg": 40},
          "objects": [{"type": ")",
      type, R"(", "file": ")", file, R"("}]})");
}

// The model's placed triangles as one binary PLY mesh: each instance's
// vertices once, in float, with normals where every mesh has them.
absl::Status WritePly(const Model& m, const std::string& path) {
  size_t vertices = 0, faces = 0;
  bool normals = true;
  for (const ModelInstance& inst : m.instances) {
    const MeshData& d = m.meshes[inst.mesh].data;
    vertices += d.positions.size();
    faces += d.triangles.size();
    normals = normals && d.normals.size() == d.positions.size();
  }
  std::ofstream out(path, std::ios::binary);
  if (!out) return absl::InternalError(absl::StrCat(path, ": cannot write"));
  out << "ply\nformat binary_little_endian 1.0\nelement vertex " << vertices
      << "\nproperty float x\nproperty float y\nproperty float z\n";
  if (normals) out << "property float nx\nproperty float ny\nproperty float nz\n";
  out << "element face " << faces << "\nproperty list uchar int vertex_indices\nend_header\n";
  for (const ModelInstance& inst : m.instances) {
    const MeshData& d = m.meshes[inst.mesh].data;
    const glm::dmat3 nx = glm::transpose(glm::inverse(glm::dmat3(inst.transform)));
    for (size_t i = 0; i < d.positions.size(); ++i) {
      const Vec3 p = Vec3(inst.transform * glm::dvec4(d.positions[i], 1));
      float f[6] = {static_cast<float>(p.x), static_cast<float>(p.y), static_cast<float>(p.z)};
      if (normals) {
        const Vec3 n = nx * d.normals[i];
        f[3] = static_cast<float>(n.x), f[4] = static_cast<float>(n.y),
        f[5] = static_cast<float>(n.z);
      }
      out.write(reinterpret_cast<const char*>(f), normals ? 24 : 12);
    }
  }
  int32_t base = 0;
  for (const ModelInstance& inst : m.instances) {
    const MeshData& d = m.meshes[inst.mesh].data;
    for (const MeshTriangle& t : d.triangles) {
      const uint8_t three = 3;
      out.write(reinterpret_cast<const char*>(&three), 1);
      for (uint32_t v : t.v) {
        const int32_t idx = base + static_cast<int32_t>(v);
        out.write(reinterpret_cast<const char*>(&idx), 4);
      }
    }
    base += static_cast<int32_t>(d.positions.size());
  }
  return out ? absl::OkStatus() : absl::InternalError(absl::StrCat(path, ": write failed"));
}

struct Load {
  double seconds;
  uint64_t elements;
  size_t store_bytes;
};

absl::StatusOr<Load> Parse(const std::string& json) {
  const auto t0 = std::chrono::steady_clock::now();
  auto scene = ParseScene(json, "/");
  if (!scene.ok()) return scene.status();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Load{s, scene->elements.size(), scene->elements.HeapBytes()};
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int ModelLoadBench(const std::string& model, const std::string& ply, const std::string& csv,
                   int repeat) {
  const std::string dir = std::filesystem::path(model).parent_path().string();
  auto m = LoadModel(model, [&dir](const std::string& name) -> absl::StatusOr<std::string> {
    return (std::filesystem::path(dir) / name).string();
  });
  if (!m.ok()) {
    std::fprintf(stderr, "%s\n", std::string(m.status().message()).c_str());
    return 1;
  }
  if (absl::Status st = WritePly(*m, ply); !st.ok()) {
    std::fprintf(stderr, "%s\n", std::string(st.message()).c_str());
    return 1;
  }
  uint64_t model_bytes = std::filesystem::file_size(model);
  auto side = ModelSideFiles(model);
  if (side.ok())
    for (const std::string& s : *side) model_bytes += std::filesystem::file_size(dir + "/" + s);
  const uint64_t ply_bytes = std::filesystem::file_size(ply);
  const bool obj = model.ends_with(".obj") || model.ends_with(".OBJ");
  const std::string model_json = OneObjectScene(obj ? "obj" : "gltf", model);
  const std::string ply_json = OneObjectScene("mesh", ply);
  std::vector<double> model_s, ply_s;
  Load a{}, b{};
  for (int r = 0; r < repeat; ++r) {
    for (bool first : {r % 2 == 0, r % 2 != 0}) {
      auto l = Parse(first ? model_json : ply_json);
      if (!l.ok()) {
        std::fprintf(stderr, "%s\n", std::string(l.status().message()).c_str());
        return 1;
      }
      (first ? model_s : ply_s).push_back(l->seconds);
      (first ? a : b) = *l;
    }
  }
  const double ms = Median(model_s), ps = Median(ply_s);
  const double tris = static_cast<double>(a.elements);
  std::ofstream out(csv, std::ios::app);
  if (out.tellp() == 0)
    out << "model,triangles,model_load_s,ply_load_s,load_ratio,model_file_bytes_per_triangle,"
           "ply_file_bytes_per_triangle,model_store_bytes_per_triangle,"
           "ply_store_bytes_per_triangle,ply_triangles\n";
  out << absl::StrFormat("%s,%d,%.4f,%.4f,%.3f,%.1f,%.1f,%.1f,%.1f,%d\n",
                         std::filesystem::path(model).filename().string(), a.elements, ms, ps,
                         ms / ps, model_bytes / tris, ply_bytes / tris, a.store_bytes / tris,
                         b.store_bytes / static_cast<double>(b.elements), b.elements);
  std::printf(
      "%s: %llu triangles; load %.4f s (PLY %.4f s, %.2fx); file %.1f B/triangle (PLY %.1f); "
      "store %.1f B/triangle (PLY %.1f)\n",
      model.c_str(), static_cast<unsigned long long>(a.elements), ms, ps, ms / ps,
      model_bytes / tris, ply_bytes / tris, a.store_bytes / tris,
      b.store_bytes / static_cast<double>(b.elements));
  return 0;
}

}  // namespace treeray
