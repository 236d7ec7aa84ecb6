#include "common/model_loader.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "common/image.h"
#include "common/status_macros.h"
#include "glm/gtc/matrix_transform.hpp"
#include "glm/gtc/quaternion.hpp"

namespace treeray {
namespace {

// glTF's roughness above which a surface is rough: its mirror reflection
// and its highlight are dropped, and its colour all goes to diffuse.
constexpr double kRoughAbove = 0.5;
// The Phong exponent of a mirror-smooth glTF surface (roughness 0), where
// 2/roughness⁴ − 2 has no finite value.
constexpr double kSmoothestShininess = 10000;
// Bounds on the node graph's walk: a graph that shares nodes can name
// exponentially many instances.
constexpr size_t kMaxNodeVisits = size_t{1} << 22;
// The most elements an accessor with no buffer view (zeros, but for its
// sparse values) may have: 400 MB of decoded numbers at most.
constexpr size_t kMaxZeroAccessorElements = size_t{1} << 24;

absl::Status FileError(const std::string& file, const std::string& where, const std::string& what) {
  return absl::InvalidArgumentError(where.empty() ? absl::StrCat(file, ": ", what)
                                                  : absl::StrCat(file, ": ", where, ": ", what));
}

bool IsGlb(const std::string& path) { return absl::EndsWith(absl::AsciiStrToLower(path), ".glb"); }

absl::StatusOr<std::string> ReadWhole(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open model file"));
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The JSON chunk of a .glb, or the text of a .gltf.
absl::StatusOr<std::string> GltfJsonText(const std::string& path, const std::string& bytes) {
  if (!IsGlb(path)) return bytes;
  uint32_t header[5];
  if (bytes.size() < sizeof(header) || bytes.compare(0, 4, "glTF") != 0)
    return FileError(path, "", "not a binary glTF file (no 'glTF' header)");
  std::memcpy(header, bytes.data(), sizeof(header));
  if (header[1] != 2)
    return FileError(
        path, "",
        absl::StrCat("binary glTF version ", header[1], " is not supported (glTF 2.0 only)"));
  const uint64_t json_length = header[3];
  if (header[4] != 0x4E4F534Au || 20 + json_length > bytes.size())
    return FileError(path, "", "binary glTF: the first chunk is not a whole JSON chunk");
  return bytes.substr(20, json_length);
}

// %XX escapes decoded, as tinygltf decodes a URI before it reads the file.
std::string UriDecoded(const std::string& uri) {
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] == '%' && i + 2 < uri.size() && absl::ascii_isxdigit(uri[i + 1]) &&
        absl::ascii_isxdigit(uri[i + 2])) {
      out.push_back(static_cast<char>(std::stoi(uri.substr(i + 1, 2), nullptr, 16)));
      i += 2;
    } else if (uri[i] == '+') {
      out.push_back(' ');
    } else {
      out.push_back(uri[i]);
    }
  }
  return out;
}

// The extensions the reader honours.
bool ExtensionRead(const std::string& name) {
  static const std::set<std::string> kRead = {
      "KHR_lights_punctual",   "KHR_materials_transmission",
      "KHR_materials_ior",     "KHR_materials_emissive_strength",
      "KHR_materials_unlit",   "KHR_mesh_quantization",
      "KHR_texture_transform",
  };
  return kRead.contains(name);
}

// The shape of the glTF JSON that the reader relies on, checked before
// tinygltf reads it: tinygltf passes over a field of the wrong type (a
// mesh's "primitives" as an object, a "scene" as a string) as if it were
// absent, and the model would load with parts missing.
class GltfShape {
 public:
  explicit GltfShape(const std::string& file) : file_(file) {}

  absl::Status Check(const nlohmann::json& j) {
    if (!j.is_object()) return Fail("", "expected a JSON object");
    // glTF 1.0 differs throughout (its "scene" is a name): said as such.
    const nlohmann::json* version = nullptr;
    if (j.contains("asset") && j["asset"].is_object() && j["asset"].contains("version"))
      version = &j["asset"]["version"];
    if (version == nullptr || !version->is_string())
      return Fail("asset.version", "required (a glTF 2.0 file says \"2.0\")");
    if (!absl::StartsWith(version->get<std::string>(), "2."))
      return Fail("asset.version", absl::StrCat("glTF ", version->get<std::string>(),
                                                " is not supported (glTF 2.0 only)"));
    TR_RETURN_IF_ERROR(Index(j, "scene", ""));
    TR_RETURN_IF_ERROR(Objects(
        j, "scenes", "",
        [&](const nlohmann::json& o, const std::string& at) { return Indices(o, "nodes", at); }));
    TR_RETURN_IF_ERROR(Objects(j, "nodes", "", [&](const nlohmann::json& o, const std::string& at) {
      TR_RETURN_IF_ERROR(Index(o, "mesh", at));
      TR_RETURN_IF_ERROR(Index(o, "camera", at));
      TR_RETURN_IF_ERROR(Indices(o, "children", at));
      for (const auto& [k, n] : {std::pair{"matrix", 16}, std::pair{"translation", 3},
                                 std::pair{"rotation", 4}, std::pair{"scale", 3}})
        TR_RETURN_IF_ERROR(Numbers(o, k, n, at));
      return absl::OkStatus();
    }));
    TR_RETURN_IF_ERROR(
        Objects(j, "meshes", "", [&](const nlohmann::json& o, const std::string& at) {
          if (!o.contains("primitives")) return Fail(at + ".primitives", "required field missing");
          if (!o["primitives"].is_array() || o["primitives"].empty())
            return Fail(at + ".primitives", "expected a non-empty array");
          return Objects(o, "primitives", at, [&](const nlohmann::json& p, const std::string& pat) {
            if (!p.contains("attributes") || !p["attributes"].is_object())
              return Fail(pat + ".attributes", "expected an object");
            for (const auto& [name, v] : p["attributes"].items())
              if (!v.is_number_unsigned())
                return Fail(absl::StrCat(pat, ".attributes.", name), "expected an accessor index");
            for (const char* k : {"indices", "material", "mode"})
              TR_RETURN_IF_ERROR(Index(p, k, pat));
            return absl::OkStatus();
          });
        }));
    TR_RETURN_IF_ERROR(
        Objects(j, "accessors", "", [&](const nlohmann::json& o, const std::string& at) {
          for (const char* k : {"bufferView", "byteOffset", "componentType", "count"})
            TR_RETURN_IF_ERROR(Index(o, k, at));
          if (!o.contains("type") || !o["type"].is_string())
            return Fail(at + ".type", "expected a string");
          return absl::OkStatus();
        }));
    TR_RETURN_IF_ERROR(
        Objects(j, "bufferViews", "", [&](const nlohmann::json& o, const std::string& at) {
          for (const char* k : {"buffer", "byteOffset", "byteLength", "byteStride"})
            TR_RETURN_IF_ERROR(Index(o, k, at));
          return absl::OkStatus();
        }));
    TR_RETURN_IF_ERROR(
        Objects(j, "buffers", "", [&](const nlohmann::json& o, const std::string& at) {
          TR_RETURN_IF_ERROR(Index(o, "byteLength", at));
          if (o.contains("uri") && !o["uri"].is_string())
            return Fail(at + ".uri", "expected a string");
          return absl::OkStatus();
        }));
    TR_RETURN_IF_ERROR(
        Objects(j, "materials", "", [&](const nlohmann::json& o, const std::string& at) {
          TR_RETURN_IF_ERROR(Numbers(o, "emissiveFactor", 3, at));
          if (!o.contains("pbrMetallicRoughness")) return absl::OkStatus();
          const nlohmann::json& pbr = o["pbrMetallicRoughness"];
          const std::string pat = at + ".pbrMetallicRoughness";
          if (!pbr.is_object()) return Fail(pat, "expected an object");
          TR_RETURN_IF_ERROR(Numbers(pbr, "baseColorFactor", 4, pat));
          for (const char* k : {"metallicFactor", "roughnessFactor"})
            if (pbr.contains(k) && !pbr[k].is_number())
              return Fail(pat + "." + k, "expected a number");
          return absl::OkStatus();
        }));
    TR_RETURN_IF_ERROR(
        Objects(j, "cameras", "", [&](const nlohmann::json& o, const std::string& at) {
          if (!o.contains("type") || !o["type"].is_string())
            return Fail(at + ".type", "expected a string");
          return absl::OkStatus();
        }));
    for (const char* k : {"extensionsUsed", "extensionsRequired"})
      if (j.contains(k)) {
        if (!j[k].is_array()) return Fail(k, "expected an array of strings");
        for (size_t i = 0; i < j[k].size(); ++i)
          if (!j[k][i].is_string()) return Fail(absl::StrCat(k, "[", i, "]"), "expected a string");
      }
    // Before tinygltf reads the file: one it cannot read without the
    // extension (a Draco mesh has accessors with no buffer view) is named
    // by the extension, not by what tinygltf trips over.
    if (j.contains("extensionsRequired"))
      for (size_t i = 0; i < j["extensionsRequired"].size(); ++i) {
        const std::string e = j["extensionsRequired"][i].get<std::string>();
        if (!ExtensionRead(e))
          return Fail(absl::StrCat("extensionsRequired[", i, "]"),
                      absl::StrCat("required extension ", e, " is not supported"));
      }
    return absl::OkStatus();
  }

 private:
  absl::Status Fail(const std::string& at, const std::string& what) const {
    return FileError(file_, at, what);
  }
  static std::string Join(const std::string& at, const std::string& key) {
    return at.empty() ? key : at + "." + key;
  }
  absl::Status Index(const nlohmann::json& o, const char* key, const std::string& at) const {
    if (o.contains(key) && !o[key].is_number_unsigned())
      return Fail(Join(at, key), "expected a non-negative integer");
    return absl::OkStatus();
  }
  absl::Status Indices(const nlohmann::json& o, const char* key, const std::string& at) const {
    if (!o.contains(key)) return absl::OkStatus();
    if (!o[key].is_array()) return Fail(Join(at, key), "expected an array of indices");
    for (size_t i = 0; i < o[key].size(); ++i)
      if (!o[key][i].is_number_unsigned())
        return Fail(absl::StrCat(Join(at, key), "[", i, "]"), "expected a non-negative integer");
    return absl::OkStatus();
  }
  absl::Status Numbers(const nlohmann::json& o, const char* key, size_t n,
                       const std::string& at) const {
    if (!o.contains(key)) return absl::OkStatus();
    const nlohmann::json& a = o[key];
    if (!a.is_array() || a.size() != n)
      return Fail(Join(at, key), absl::StrCat("expected ", n, " numbers"));
    for (size_t i = 0; i < n; ++i)
      if (!a[i].is_number())
        return Fail(absl::StrCat(Join(at, key), "[", i, "]"), "expected a number");
    return absl::OkStatus();
  }
  template <typename Fn>
  absl::Status Objects(const nlohmann::json& o, const char* key, const std::string& at,
                       const Fn& each) const {
    if (!o.contains(key)) return absl::OkStatus();
    const nlohmann::json& a = o[key];
    if (!a.is_array()) return Fail(Join(at, key), "expected an array");
    for (size_t i = 0; i < a.size(); ++i) {
      const std::string here = absl::StrCat(Join(at, key), "[", i, "]");
      if (!a[i].is_object()) return Fail(here, "expected an object");
      TR_RETURN_IF_ERROR(each(a[i], here));
    }
    return absl::OkStatus();
  }
  const std::string& file_;
};

// The buffers a glTF names by URI (not data: URIs), decoded.
// The texture a material's map names where treeray reads it (TEXCOORD_0),
// else -1: JSON `info` is a textureInfo object.
int64_t ReadMapTexture(const nlohmann::json& info) {
  if (!info.is_object() || !info.contains("index") || !info["index"].is_number_integer()) return -1;
  if (info.contains("texCoord") &&
      !(info["texCoord"].is_number_integer() && info["texCoord"].get<int64_t>() == 0))
    return -1;
  return info["index"].get<int64_t>();
}

// The side files of a glTF: buffers, and the image files of the maps
// that are read (an image no read map names is not sent).
struct GltfSideFiles {
  std::vector<std::string> buffers;
  std::vector<std::string> images;
};
absl::StatusOr<GltfSideFiles> GltfSideFileNames(const std::string& path,
                                                const std::string& json_text) {
  nlohmann::json j = nlohmann::json::parse(json_text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) return FileError(path, "", "malformed glTF JSON");
  TR_RETURN_IF_ERROR(GltfShape(path).Check(j));
  GltfSideFiles out;
  auto add = [](std::vector<std::string>& to, const nlohmann::json& o) {
    if (!o.is_object() || !o.contains("uri") || !o["uri"].is_string()) return;
    const std::string uri = o["uri"].get<std::string>();
    if (absl::StartsWith(uri, "data:")) return;
    std::string name = UriDecoded(uri);
    if (std::find(to.begin(), to.end(), name) == to.end()) to.push_back(std::move(name));
  };
  if (j.contains("buffers"))
    for (const auto& b : j["buffers"]) add(out.buffers, b);
  if (j.contains("materials") && j.contains("textures") && j["textures"].is_array() &&
      j.contains("images") && j["images"].is_array())
    for (const auto& m : j["materials"]) {
      if (!m.is_object()) continue;
      std::vector<int64_t> used;
      if (m.contains("pbrMetallicRoughness") && m["pbrMetallicRoughness"].is_object() &&
          m["pbrMetallicRoughness"].contains("baseColorTexture"))
        used.push_back(ReadMapTexture(m["pbrMetallicRoughness"]["baseColorTexture"]));
      if (m.contains("emissiveTexture")) used.push_back(ReadMapTexture(m["emissiveTexture"]));
      for (int64_t t : used) {
        if (t < 0 || static_cast<size_t>(t) >= j["textures"].size()) continue;
        const auto& tex = j["textures"][static_cast<size_t>(t)];
        if (!tex.is_object() || !tex.contains("source") || !tex["source"].is_number_integer())
          continue;
        const int64_t src = tex["source"].get<int64_t>();
        if (src < 0 || static_cast<size_t>(src) >= j["images"].size()) continue;
        add(out.images, j["images"][static_cast<size_t>(src)]);
      }
    }
  return out;
}

// tinygltf's file access, routed through the model's resolver and to its
// buffers alone: image files are read by the reader, for the maps it uses.
struct GltfFiles {
  const SideFileResolver* resolve = nullptr;
  std::set<std::string> buffers;
  absl::Status status;  // the first side file the resolver refused

  static std::string Name(const std::string& joined) {
    return std::filesystem::path(joined).lexically_normal().string();
  }
  static bool Exists(const std::string& joined, void* self) {
    auto* f = static_cast<GltfFiles*>(self);
    const std::string name = Name(joined);
    if (!f->buffers.contains(name)) return false;
    absl::StatusOr<std::string> where = (*f->resolve)(name);
    if (!where.ok()) {
      if (f->status.ok()) f->status = where.status();
      return false;
    }
    return std::filesystem::exists(*where);
  }
  static std::string Expand(const std::string& path, void*) { return path; }
  static bool Read(std::vector<unsigned char>* out, std::string* err, const std::string& joined,
                   void* self) {
    auto* f = static_cast<GltfFiles*>(self);
    absl::StatusOr<std::string> where = (*f->resolve)(Name(joined));
    if (!where.ok()) {
      *err = std::string(where.status().message());
      return false;
    }
    std::ifstream in(*where, std::ios::binary);
    if (!in) {
      *err = "cannot open " + *where;
      return false;
    }
    out->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return true;
  }
  static bool Write(std::string* err, const std::string&, const std::vector<unsigned char>&,
                    void*) {
    *err = "treeray writes no glTF file";
    return false;
  }
};

// An image embedded in the file (a buffer view or a data URI), kept
// encoded: it is decoded only if a map that is read names it.
bool KeepEncodedImage(tinygltf::Image* image, const int, std::string*, std::string*, int, int,
                      const unsigned char* bytes, int size, void*) {
  image->image.assign(bytes, bytes + size);
  image->as_is = true;
  return true;
}

// An image side file's bytes, by the name the model gives it; errors name
// the model and `at`.
absl::StatusOr<std::string> ReadImageFile(const std::string& path, const std::string& at,
                                          const std::string& name,
                                          const SideFileResolver& resolve) {
  absl::StatusOr<std::string> where = resolve(name);
  if (!where.ok())
    return absl::Status(where.status().code(), absl::StrCat(path, ": ", at, ": image '", name,
                                                            "': ", where.status().message()));
  absl::StatusOr<std::string> file = ReadWhole(*where);
  if (!file.ok())
    return absl::NotFoundError(absl::StrCat(path, ": ", at, ": missing image file '", name,
                                            "' (looked for ", *where, ")"));
  return file;
}

// `bytes` (PNG or JPEG) decoded into `t`'s size and texels.
absl::Status DecodeTextureInto(const std::string& path, const std::string& at,
                               const std::string& bytes, Texture& t) {
  absl::StatusOr<Rgb8Image> rgb = DecodeRgb8(bytes, kMaxTextureTexels);
  if (!rgb.ok()) return FileError(path, at, std::string(rgb.status().message()));
  t.width = static_cast<uint32_t>(rgb->width);
  t.height = static_cast<uint32_t>(rgb->height);
  t.texels = std::move(rgb->rgb);
  return CheckTexture(t, absl::StrCat(path, ": ", at));
}

// Fails when `next` would take the model's textures past kMaxSceneTextureBytes.
absl::Status CheckTextureBytes(const std::string& path, const std::string& at,
                               const TextureSet& held, const Texture& next) {
  uint64_t bytes = next.bytes();
  for (const auto& t : held) bytes += t->bytes();
  if (bytes > kMaxSceneTextureBytes)
    return FileError(path, at,
                     absl::StrCat("textures of more than ", kMaxSceneTextureBytes, " bytes"));
  return absl::OkStatus();
}

// Reads one glTF file: the checks tinygltf leaves to its caller, and the
// walk of the node graph.
class GltfReader {
 public:
  GltfReader(const std::string& path, const tinygltf::Model& m, const SideFileResolver& resolve,
             const ModelReadOptions& options, Model& out)
      : path_(path), m_(m), resolve_(resolve), options_(options), out_(out) {}

  absl::Status Read() {
    TR_RETURN_IF_ERROR(CheckExtensions());
    for (size_t i = 0; i < m_.materials.size(); ++i) {
      TR_ASSIGN_OR_RETURN(Material mat, MaterialAt(i));
      out_.materials.push_back(std::move(mat));
    }
    mesh_parts_.resize(m_.meshes.size());
    mesh_read_.assign(m_.meshes.size(), false);
    std::vector<int> roots;
    if (!m_.scenes.empty()) {
      const int scene = m_.defaultScene >= 0 ? m_.defaultScene : 0;
      TR_RETURN_IF_ERROR(InRange(scene, m_.scenes.size(), "scene", "scene", "scenes"));
      roots = m_.scenes[static_cast<size_t>(scene)].nodes;
      root_path_ = absl::StrCat("scenes[", scene, "].nodes");
    } else {
      // No scene: every node that is no other's child, in index order.
      std::vector<bool> child(m_.nodes.size(), false);
      for (const tinygltf::Node& n : m_.nodes)
        for (int c : n.children)
          if (c >= 0 && static_cast<size_t>(c) < child.size()) child[static_cast<size_t>(c)] = true;
      for (size_t i = 0; i < m_.nodes.size(); ++i)
        if (!child[i]) roots.push_back(static_cast<int>(i));
      root_path_ = "nodes";
    }
    on_path_.assign(m_.nodes.size(), false);
    for (size_t i = 0; i < roots.size(); ++i)
      TR_RETURN_IF_ERROR(Visit(roots[i], glm::dmat4(1.0), absl::StrCat(root_path_, "[", i, "]")));
    return absl::OkStatus();
  }

 private:
  // OK when 0 <= index < count; else "<what> <index> out of range (<count>
  // <plural>)" at `at`.
  absl::Status InRange(int64_t index, size_t count, const std::string& at, const char* what,
                       const char* plural) const {
    if (index >= 0 && static_cast<uint64_t>(index) < count) return absl::OkStatus();
    return FileError(path_, at,
                     absl::StrCat(what, " ", index, " out of range (", count, " ", plural, ")"));
  }

  absl::Status CheckExtensions() {
    for (size_t i = 0; i < m_.extensionsRequired.size(); ++i)
      if (!ExtensionRead(m_.extensionsRequired[i]))
        return FileError(
            path_, absl::StrCat("extensionsRequired[", i, "]"),
            absl::StrCat("required extension ", m_.extensionsRequired[i], " is not supported"));
    return absl::OkStatus();
  }

  static absl::StatusOr<double> Factor(const std::string& file, const std::string& where, double v,
                                       double lo, double hi) {
    if (!(v >= lo && v <= hi))
      return FileError(file, where, absl::StrCat(v, " out of range ", lo, "..", hi));
    return v;
  }

  // A number field of a material extension, or `fallback` where it has none.
  static double ExtensionNumber(const tinygltf::ExtensionMap& ext, const std::string& name,
                                const std::string& field, double fallback) {
    auto it = ext.find(name);
    if (it == ext.end() || !it->second.Has(field)) return fallback;
    const tinygltf::Value& v = it->second.Get(field);
    return v.IsNumber() || v.IsInt() ? v.GetNumberAsDouble() : std::nan("");
  }

  absl::StatusOr<Material> MaterialAt(size_t i) {
    const tinygltf::Material& g = m_.materials[i];
    const std::string at = absl::StrCat("materials[", i, "]");
    const auto& pbr = g.pbrMetallicRoughness;
    if (pbr.baseColorFactor.size() != 4)
      return FileError(path_, at + ".pbrMetallicRoughness.baseColorFactor", "expected 4 numbers");
    Vec3 base;
    for (int k = 0; k < 3; ++k) {
      TR_ASSIGN_OR_RETURN(
          base[k], Factor(path_, absl::StrCat(at, ".pbrMetallicRoughness.baseColorFactor[", k, "]"),
                          pbr.baseColorFactor[static_cast<size_t>(k)], 0, 1));
    }
    TR_ASSIGN_OR_RETURN(
        const double metal,
        Factor(path_, at + ".pbrMetallicRoughness.metallicFactor", pbr.metallicFactor, 0, 1));
    TR_ASSIGN_OR_RETURN(
        const double rough,
        Factor(path_, at + ".pbrMetallicRoughness.roughnessFactor", pbr.roughnessFactor, 0, 1));
    TR_ASSIGN_OR_RETURN(
        const double transmission,
        Factor(path_, at + ".extensions.KHR_materials_transmission.transmissionFactor",
               ExtensionNumber(g.extensions, "KHR_materials_transmission", "transmissionFactor", 0),
               0, 1));
    const double ior = ExtensionNumber(g.extensions, "KHR_materials_ior", "ior", 1.5);
    if (!(ior > 0) || !std::isfinite(ior))
      return FileError(path_, at + ".extensions.KHR_materials_ior.ior",
                       absl::StrCat(ior, " must be > 0"));
    const double strength =
        ExtensionNumber(g.extensions, "KHR_materials_emissive_strength", "emissiveStrength", 1);
    if (!(strength >= 0) || !std::isfinite(strength))
      return FileError(path_, at + ".extensions.KHR_materials_emissive_strength.emissiveStrength",
                       absl::StrCat(strength, " must be >= 0"));
    Vec3 emissive(0);
    if (!g.emissiveFactor.empty()) {
      if (g.emissiveFactor.size() != 3)
        return FileError(path_, at + ".emissiveFactor", "expected 3 numbers");
      for (int k = 0; k < 3; ++k) {
        TR_ASSIGN_OR_RETURN(emissive[k], Factor(path_, absl::StrCat(at, ".emissiveFactor[", k, "]"),
                                                g.emissiveFactor[static_cast<size_t>(k)], 0, 1));
      }
    }
    Material out;
    out.name = g.name.empty() ? at : g.name;
    out.emission = emissive * strength;
    if (g.extensions.contains("KHR_materials_unlit")) {
      out.diffuse = Vec3(0);
      out.emission += base;
      if (pbr.baseColorTexture.index < 0) return out;
      // Its colour is the base colour times the map: an emission map, where
      // no emissive part is added that the map must not multiply.
      if (emissive != Vec3(0) || g.emissiveTexture.index >= 0) {
        out_.dropped.push_back(at + ": an unlit material's baseColorTexture beside its emissive");
        return out;
      }
      TR_ASSIGN_OR_RETURN(const Map map, MapTexture(pbr.baseColorTexture,
                                                    at + ".pbrMetallicRoughness.baseColorTexture"));
      out.emission_map = map.texture;
      out.emission_uv = map.uv;
      return out;
    }
    const Vec3 dielectric = base * (1 - metal);
    out.transmit = dielectric * transmission;
    out.fresnel = transmission > 0;
    out.ior = ior;
    if (rough <= kRoughAbove) {
      out.diffuse = dielectric * (1 - transmission);
      out.reflect = base * metal;
      out.specular = Vec3(0.04 * (1 - metal));
      const double r4 = rough * rough * rough * rough;
      out.shininess = r4 > 0 ? std::min(2 / r4 - 2, kSmoothestShininess) : kSmoothestShininess;
    } else {
      out.diffuse = base - out.transmit;
      out.specular = Vec3(0);
      out.shininess = 0;
    }
    for (const auto& [name, value] : g.extensions)
      if (!absl::StrContains("KHR_materials_transmission KHR_materials_ior "
                             "KHR_materials_emissive_strength KHR_materials_unlit",
                             name))
        out_.dropped.push_back(absl::StrCat(at, ": ", name));
    TR_ASSIGN_OR_RETURN(
        const Map base_map,
        MapTexture(pbr.baseColorTexture, at + ".pbrMetallicRoughness.baseColorTexture"));
    TR_ASSIGN_OR_RETURN(const Map emission_map,
                        MapTexture(g.emissiveTexture, at + ".emissiveTexture"));
    out.base_map = base_map.texture;
    out.base_uv = base_map.uv;
    out.emission_map = emission_map.texture;
    out.emission_uv = emission_map.uv;
    for (const auto& [what, index] :
         {std::pair{"normalTexture", g.normalTexture.index},
          std::pair{"occlusionTexture", g.occlusionTexture.index},
          std::pair{"metallicRoughnessTexture", pbr.metallicRoughnessTexture.index}})
      if (index >= 0) out_.dropped.push_back(absl::StrCat(at, ": ", what));
    if (g.alphaMode != "OPAQUE")
      out_.dropped.push_back(absl::StrCat(at, ": alphaMode ", g.alphaMode));
    return out;
  }

  // A material's map: the Model::textures index (kNoTexture: none, or one
  // that is not read, which is said) and its coordinates' transform.
  struct Map {
    uint32_t texture = kNoTexture;
    UvTransform uv;
  };
  template <typename Info>
  absl::StatusOr<Map> MapTexture(const Info& info, const std::string& at) {
    if (info.index < 0 || !options_.maps) return Map{};
    Map map;
    int tex_coord = info.texCoord;
    if (auto it = info.extensions.find("KHR_texture_transform"); it != info.extensions.end()) {
      TR_ASSIGN_OR_RETURN(
          map.uv,
          TextureTransform(it->second, at + ".extensions.KHR_texture_transform", tex_coord));
    }
    if (tex_coord != 0) {
      out_.dropped.push_back(
          absl::StrCat(at, ": TEXCOORD_", tex_coord, " (only TEXCOORD_0 is read)"));
      return Map{};
    }
    TR_RETURN_IF_ERROR(
        InRange(info.index, m_.textures.size(), at + ".index", "texture", "textures"));
    if (auto it = texture_of_.find(info.index); it != texture_of_.end()) {
      map.texture = it->second;
      return map;
    }
    TR_ASSIGN_OR_RETURN(Texture t, TextureAt(info.index));
    TR_RETURN_IF_ERROR(CheckTextureBytes(path_, at, out_.textures, t));
    map.texture = static_cast<uint32_t>(out_.textures.size());
    out_.textures.push_back(std::make_shared<const Texture>(std::move(t)));
    texture_of_[info.index] = map.texture;
    return map;
  }

  // KHR_texture_transform's offset, rotation and scale as one transform;
  // its texCoord, where given, replaces the map's in `tex_coord`.
  absl::StatusOr<UvTransform> TextureTransform(const tinygltf::Value& x, const std::string& at,
                                               int& tex_coord) {
    if (!x.IsObject()) return FileError(path_, at, "expected an object");
    // Offsets and scales are bounded (UvTransform::kLimit), rotations only finite.
    auto number = [&](const tinygltf::Value& v, const std::string& where,
                      double limit = UvTransform::kLimit) -> absl::StatusOr<double> {
      const double d = v.IsNumber() || v.IsInt() ? v.GetNumberAsDouble() : std::nan("");
      if (!(std::abs(d) <= limit))
        return FileError(path_, where,
                         limit == UvTransform::kLimit
                             ? "expected a finite number of magnitude at most 2^32"
                             : "expected a finite number");
      return d;
    };
    auto pair = [&](const char* field, double fallback) -> absl::StatusOr<std::array<double, 2>> {
      if (!x.Has(field)) return std::array<double, 2>{fallback, fallback};
      const tinygltf::Value& v = x.Get(field);
      const std::string where = absl::StrCat(at, ".", field);
      if (!v.IsArray() || v.ArrayLen() != 2) return FileError(path_, where, "expected 2 numbers");
      std::array<double, 2> out;
      for (int k = 0; k < 2; ++k) {
        TR_ASSIGN_OR_RETURN(out[static_cast<size_t>(k)],
                            number(v.Get(k), absl::StrCat(where, "[", k, "]")));
      }
      return out;
    };
    TR_ASSIGN_OR_RETURN(const auto offset, pair("offset", 0));
    TR_ASSIGN_OR_RETURN(const auto scale, pair("scale", 1));
    double rotation = 0;
    if (x.Has("rotation")) {
      TR_ASSIGN_OR_RETURN(rotation, number(x.Get("rotation"), at + ".rotation",
                                           std::numeric_limits<double>::max()));
    }
    if (x.Has("texCoord")) {
      const tinygltf::Value& v = x.Get("texCoord");
      if (!v.IsInt() || v.GetNumberAsInt() < 0)
        return FileError(path_, at + ".texCoord", "expected an integer >= 0");
      tex_coord = v.GetNumberAsInt();
    }
    return UvTransform::FromOffsetRotationScale(offset[0], offset[1], rotation, scale[0], scale[1]);
  }

  // glTF texture `ti` decoded, with its sampler's wrap modes.
  absl::StatusOr<Texture> TextureAt(int ti) {
    const tinygltf::Texture& gt = m_.textures[static_cast<size_t>(ti)];
    const std::string at = absl::StrCat("textures[", ti, "]");
    TR_RETURN_IF_ERROR(InRange(gt.source, m_.images.size(), at + ".source", "image", "images"));
    Texture t;
    t.name = absl::StrCat(std::filesystem::path(path_).filename().string(), "#", at);
    if (gt.sampler >= 0) {
      TR_RETURN_IF_ERROR(
          InRange(gt.sampler, m_.samplers.size(), at + ".sampler", "sampler", "samplers"));
      const tinygltf::Sampler& s = m_.samplers[static_cast<size_t>(gt.sampler)];
      const std::string s_at = absl::StrCat("samplers[", gt.sampler, "]");
      TR_ASSIGN_OR_RETURN(t.wrap_u, WrapOf(s.wrapS, s_at + ".wrapS"));
      TR_ASSIGN_OR_RETURN(t.wrap_v, WrapOf(s.wrapT, s_at + ".wrapT"));
    }
    const tinygltf::Image& img = m_.images[static_cast<size_t>(gt.source)];
    const std::string i_at = absl::StrCat("images[", gt.source, "]");
    std::string bytes;
    if (!img.image.empty()) {
      bytes.assign(img.image.begin(), img.image.end());
    } else if (!img.uri.empty() && !absl::StartsWith(img.uri, "data:")) {
      TR_ASSIGN_OR_RETURN(
          bytes, ReadImageFile(path_, i_at, GltfFiles::Name(UriDecoded(img.uri)), resolve_));
    } else {
      return FileError(path_, i_at, "no image data");
    }
    TR_RETURN_IF_ERROR(DecodeTextureInto(path_, i_at, bytes, t));
    return t;
  }

  absl::StatusOr<TextureWrap> WrapOf(int mode, const std::string& at) {
    switch (mode) {
      case -1:  // absent: glTF's default
      case TINYGLTF_TEXTURE_WRAP_REPEAT:
        return TextureWrap::kRepeat;
      case TINYGLTF_TEXTURE_WRAP_CLAMP_TO_EDGE:
        return TextureWrap::kClampToEdge;
      case TINYGLTF_TEXTURE_WRAP_MIRRORED_REPEAT:
        return TextureWrap::kMirroredRepeat;
    }
    return FileError(path_, at, absl::StrCat("unknown wrap mode ", mode));
  }

  // A node's transform of its children: its matrix, or T·R·S.
  absl::StatusOr<glm::dmat4> LocalTransform(const tinygltf::Node& n, const std::string& at) {
    glm::dmat4 m(1.0);
    if (!n.matrix.empty()) {
      if (n.matrix.size() != 16) return FileError(path_, at + ".matrix", "expected 16 numbers");
      for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) m[c][r] = n.matrix[static_cast<size_t>(4 * c + r)];
    } else {
      if (!n.translation.empty() && n.translation.size() != 3)
        return FileError(path_, at + ".translation", "expected 3 numbers");
      if (!n.rotation.empty() && n.rotation.size() != 4)
        return FileError(path_, at + ".rotation", "expected 4 numbers");
      if (!n.scale.empty() && n.scale.size() != 3)
        return FileError(path_, at + ".scale", "expected 3 numbers");
      glm::dmat4 t(1.0), r(1.0), s(1.0);
      if (!n.translation.empty())
        t[3] = glm::dvec4(n.translation[0], n.translation[1], n.translation[2], 1);
      if (!n.rotation.empty())
        r = glm::mat4_cast(
            glm::normalize(glm::dquat(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2])));
      if (!n.scale.empty())
        s = glm::scale(glm::dmat4(1.0), Vec3(n.scale[0], n.scale[1], n.scale[2]));
      m = t * r * s;
    }
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r)
        if (!std::isfinite(m[c][r])) return FileError(path_, at, "transform is not finite");
    return m;
  }

  absl::Status Visit(int index, const glm::dmat4& parent, const std::string& at) {
    TR_RETURN_IF_ERROR(InRange(index, m_.nodes.size(), at, "node", "nodes"));
    const size_t i = static_cast<size_t>(index);
    if (on_path_[i])
      return FileError(path_, absl::StrCat("nodes[", i, "]"),
                       "the node graph is recursive (the node is its own ancestor)");
    if (++visits_ > kMaxNodeVisits)
      return FileError(
          path_, "nodes",
          absl::StrCat("the node graph names more than ", kMaxNodeVisits, " node instances"));
    const tinygltf::Node& n = m_.nodes[i];
    const std::string here = absl::StrCat("nodes[", i, "]");
    if (n.skin >= 0) out_.dropped.push_back(here + ": its skin (the mesh is placed unposed)");
    TR_ASSIGN_OR_RETURN(const glm::dmat4 local, LocalTransform(n, here));
    const glm::dmat4 world = parent * local;
    if (n.camera >= 0) TR_RETURN_IF_ERROR(TakeCamera(n, world, here));
    TR_RETURN_IF_ERROR(TakeLight(n, world, here));
    if (n.mesh >= 0) {
      TR_RETURN_IF_ERROR(InRange(n.mesh, m_.meshes.size(), here + ".mesh", "mesh", "meshes"));
      TR_RETURN_IF_ERROR(ReadMesh(static_cast<size_t>(n.mesh)));
      if (glm::determinant(glm::dmat3(world)) == 0)
        return FileError(path_, here, "transform has a zero determinant");
      for (uint32_t part : mesh_parts_[static_cast<size_t>(n.mesh)])
        out_.instances.push_back({part, world});
    }
    on_path_[i] = true;
    for (size_t c = 0; c < n.children.size(); ++c)
      TR_RETURN_IF_ERROR(Visit(n.children[c], world, absl::StrCat(here, ".children[", c, "]")));
    on_path_[i] = false;
    return absl::OkStatus();
  }

  absl::Status TakeCamera(const tinygltf::Node& n, const glm::dmat4& world, const std::string& at) {
    if (out_.camera) return absl::OkStatus();
    TR_RETURN_IF_ERROR(InRange(n.camera, m_.cameras.size(), at + ".camera", "camera", "cameras"));
    const tinygltf::Camera& c = m_.cameras[static_cast<size_t>(n.camera)];
    const std::string where = absl::StrCat("cameras[", n.camera, "]");
    if (c.type != "perspective") {
      out_.dropped.push_back(absl::StrCat(where, ": a camera of type '", c.type, "'"));
      return absl::OkStatus();
    }
    const double yfov = c.perspective.yfov;
    if (!(yfov > 0 && yfov < M_PI))
      return FileError(path_, where + ".perspective.yfov",
                       absl::StrCat(yfov, " must be in (0, pi)"));
    if (c.perspective.aspectRatio < 0 || !std::isfinite(c.perspective.aspectRatio))
      return FileError(path_, where + ".perspective.aspectRatio", "must be > 0");
    ModelCamera cam;
    cam.spec.position = Vec3(world * glm::dvec4(0, 0, 0, 1));
    const Vec3 forward = Vec3(world * glm::dvec4(0, 0, -1, 0));
    const Vec3 up = Vec3(world * glm::dvec4(0, 1, 0, 0));
    if (!(glm::length(forward) > 0) || !(glm::length(up) > 0) ||
        !(glm::length(glm::cross(forward, up)) > 0))
      return FileError(path_, at, "the camera's node transform is degenerate");
    cam.spec.look_at = cam.spec.position + glm::normalize(forward);
    cam.spec.up = glm::normalize(up);
    cam.spec.vfov_deg = yfov * 180 / M_PI;
    cam.aspect = c.perspective.aspectRatio;
    out_.camera = cam;
    return absl::OkStatus();
  }

  absl::Status TakeLight(const tinygltf::Node& n, const glm::dmat4& world, const std::string& at) {
    auto ext = n.extensions.find("KHR_lights_punctual");
    if (ext == n.extensions.end() || !ext->second.Has("light")) return absl::OkStatus();
    const tinygltf::Value& v = ext->second.Get("light");
    const int index = v.IsInt() ? v.GetNumberAsInt() : -1;
    if (index < 0 || static_cast<size_t>(index) >= m_.lights.size())
      return FileError(path_, at + ".extensions.KHR_lights_punctual.light",
                       absl::StrCat("light out of range (", m_.lights.size(), " lights)"));
    const tinygltf::Light& g = m_.lights[static_cast<size_t>(index)];
    const std::string where = absl::StrCat("extensions.KHR_lights_punctual.lights[", index, "]");
    Light l;
    Vec3 color(1);
    if (!g.color.empty()) {
      if (g.color.size() != 3) return FileError(path_, where + ".color", "expected 3 numbers");
      color = Vec3(g.color[0], g.color[1], g.color[2]);
    }
    if (!(g.intensity >= 0) || !std::isfinite(g.intensity))
      return FileError(path_, where + ".intensity", "must be >= 0");
    l.color = color * g.intensity;
    for (int k = 0; k < 3; ++k)
      if (!(l.color[k] >= 0) || !std::isfinite(l.color[k]))
        return FileError(path_, where + ".color", "components must be >= 0");
    if (g.type == "directional") {
      l.type = Light::Type::kDirectional;
      const Vec3 d = Vec3(world * glm::dvec4(0, 0, -1, 0));
      if (!(glm::length(d) > 0)) return FileError(path_, at, "the light's direction is zero");
      l.direction = glm::normalize(d);
    } else if (g.type == "point" || g.type == "spot") {
      l.type = Light::Type::kPoint;
      l.falloff = Falloff::kInverseSquare;
      l.position = Vec3(world * glm::dvec4(0, 0, 0, 1));
      if (g.type == "spot") out_.dropped.push_back(where + ": the spot light's cone");
    } else {
      return FileError(path_, where + ".type", absl::StrCat("unknown light type '", g.type, "'"));
    }
    if (g.range > 0) out_.dropped.push_back(where + ": range");
    out_.lights.push_back(l);
    return absl::OkStatus();
  }

  // Where accessor `index`'s elements are, checked against its buffer.
  struct View {
    const unsigned char* data = nullptr;  // null: all zeros (no buffer view)
    size_t stride = 0;
    size_t count = 0;
    int component = 0;
    int components = 0;
    bool normalized = false;
  };
  static int ComponentBytes(int type) {
    switch (type) {
      case TINYGLTF_COMPONENT_TYPE_BYTE:
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        return 1;
      case TINYGLTF_COMPONENT_TYPE_SHORT:
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
        return 2;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
      case TINYGLTF_COMPONENT_TYPE_FLOAT:
        return 4;
      default:
        return 0;
    }
  }
  static const char* TypeName(int type) {
    switch (type) {
      case TINYGLTF_TYPE_SCALAR:
        return "SCALAR";
      case TINYGLTF_TYPE_VEC2:
        return "VEC2";
      case TINYGLTF_TYPE_VEC3:
        return "VEC3";
      case TINYGLTF_TYPE_VEC4:
        return "VEC4";
      default:
        return "a matrix or unknown type";
    }
  }

  absl::StatusOr<View> BufferSlice(int view_index, size_t offset, size_t stride_default,
                                   size_t count, size_t element_bytes, const std::string& at) {
    TR_RETURN_IF_ERROR(
        InRange(view_index, m_.bufferViews.size(), at, "bufferView", "buffer views"));
    const tinygltf::BufferView& bv = m_.bufferViews[static_cast<size_t>(view_index)];
    const std::string bv_at = absl::StrCat("bufferViews[", view_index, "]");
    TR_RETURN_IF_ERROR(
        InRange(bv.buffer, m_.buffers.size(), bv_at + ".buffer", "buffer", "buffers"));
    const tinygltf::Buffer& b = m_.buffers[static_cast<size_t>(bv.buffer)];
    if (bv.byteOffset > b.data.size() || bv.byteLength > b.data.size() - bv.byteOffset)
      return FileError(
          path_, bv_at,
          absl::StrCat("bytes ", bv.byteOffset, "..", bv.byteOffset + bv.byteLength,
                       " lie beyond buffer ", bv.buffer, " (", b.data.size(), " bytes)"));
    View v;
    v.stride = bv.byteStride != 0 ? bv.byteStride : stride_default;
    v.count = count;
    if (count > 0) {
      // offset + stride·(count − 1) + element_bytes ≤ byteLength, without overflow.
      const size_t len = bv.byteLength;
      const bool fits = offset <= len && element_bytes <= len - offset &&
                        (v.stride == 0 || count - 1 <= (len - offset - element_bytes) / v.stride);
      if (!fits)
        return FileError(path_, at,
                         absl::StrCat(count, " elements of ", element_bytes, " bytes lie beyond ",
                                      bv_at, " (", bv.byteLength, " bytes)"));
    }
    v.data = b.data.data() + bv.byteOffset + offset;
    return v;
  }

  static double Component(const unsigned char* p, int type, bool normalized) {
    switch (type) {
      case TINYGLTF_COMPONENT_TYPE_BYTE: {
        int8_t c;
        std::memcpy(&c, p, 1);
        return normalized ? std::max(c / 127.0, -1.0) : c;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        return normalized ? p[0] / 255.0 : p[0];
      case TINYGLTF_COMPONENT_TYPE_SHORT: {
        int16_t c;
        std::memcpy(&c, p, 2);
        return normalized ? std::max(c / 32767.0, -1.0) : c;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t c;
        std::memcpy(&c, p, 2);
        return normalized ? c / 65535.0 : c;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t c;
        std::memcpy(&c, p, 4);
        return c;
      }
      default: {
        float c;
        std::memcpy(&c, p, 4);
        return c;
      }
    }
  }

  // Accessor `index` as `components` numbers per element, with its sparse
  // substitutions; `want_type` its glTF type.
  absl::StatusOr<std::vector<double>> Numbers(int index, int want_type, const std::string& at) {
    TR_RETURN_IF_ERROR(InRange(index, m_.accessors.size(), at, "accessor", "accessors"));
    const tinygltf::Accessor& a = m_.accessors[static_cast<size_t>(index)];
    const std::string a_at = absl::StrCat("accessors[", index, "]");
    if (a.type != want_type)
      return FileError(path_, at,
                       absl::StrCat("wrong accessor type: accessor ", index, " is ",
                                    TypeName(a.type), ", expected ", TypeName(want_type)));
    const int bytes = ComponentBytes(a.componentType);
    if (bytes == 0)
      return FileError(path_, a_at + ".componentType",
                       absl::StrCat("unknown component type ", a.componentType));
    const size_t comps = static_cast<size_t>(want_type == TINYGLTF_TYPE_SCALAR ? 1 : want_type);
    const size_t element_bytes = comps * static_cast<size_t>(bytes);
    // Bounded before anything is allocated: by the buffer view it reads,
    // or, for one of zeros (sparse values only), by a cap, so that a
    // hostile count cannot ask for terabytes.
    View v;
    if (a.bufferView >= 0) {
      TR_ASSIGN_OR_RETURN(
          v, BufferSlice(a.bufferView, a.byteOffset, element_bytes, a.count, element_bytes, a_at));
    } else if (a.count > kMaxZeroAccessorElements) {
      return FileError(path_, a_at + ".count",
                       absl::StrCat(a.count, " elements with no buffer view (at most ",
                                    kMaxZeroAccessorElements, ")"));
    }
    std::vector<double> out(a.count * comps, 0.0);
    if (a.bufferView >= 0) {
      for (size_t e = 0; e < a.count; ++e)
        for (size_t k = 0; k < comps; ++k)
          out[e * comps + k] = Component(v.data + e * v.stride + k * static_cast<size_t>(bytes),
                                         a.componentType, a.normalized);
    }
    if (a.sparse.isSparse) {
      const size_t n = static_cast<size_t>(std::max(a.sparse.count, 0));
      const int ib = ComponentBytes(a.sparse.indices.componentType);
      if (ib == 0 || a.sparse.indices.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT)
        return FileError(path_, a_at + ".sparse.indices.componentType", "not an index type");
      TR_ASSIGN_OR_RETURN(View iv,
                          BufferSlice(a.sparse.indices.bufferView,
                                      static_cast<size_t>(std::max(a.sparse.indices.byteOffset, 0)),
                                      static_cast<size_t>(ib), n, static_cast<size_t>(ib),
                                      a_at + ".sparse.indices"));
      TR_ASSIGN_OR_RETURN(View vv,
                          BufferSlice(a.sparse.values.bufferView,
                                      static_cast<size_t>(std::max(a.sparse.values.byteOffset, 0)),
                                      element_bytes, n, element_bytes, a_at + ".sparse.values"));
      for (size_t s = 0; s < n; ++s) {
        const double target =
            Component(iv.data + s * static_cast<size_t>(ib), a.sparse.indices.componentType, false);
        if (!(target < static_cast<double>(a.count)))
          return FileError(
              path_, a_at + ".sparse.indices",
              absl::StrCat("index ", target, " out of range (", a.count, " elements)"));
        const size_t e = static_cast<size_t>(target);
        for (size_t k = 0; k < comps; ++k)
          out[e * comps + k] =
              Component(vv.data + s * element_bytes + k * static_cast<size_t>(bytes),
                        a.componentType, a.normalized);
      }
    }
    return out;
  }

  // The vertex indices of a primitive's corners: its index accessor, or
  // 0..vertices-1.
  absl::StatusOr<std::vector<uint32_t>> Corners(const tinygltf::Primitive& p, size_t vertices,
                                                const std::string& at) {
    std::vector<uint32_t> out;
    if (p.indices < 0) {
      out.resize(vertices);
      for (size_t i = 0; i < vertices; ++i) out[i] = static_cast<uint32_t>(i);
      return out;
    }
    if (static_cast<size_t>(p.indices) < m_.accessors.size()) {
      const int ct = m_.accessors[static_cast<size_t>(p.indices)].componentType;
      if (ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
          ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
          ct != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
        return FileError(
            path_, at + ".indices",
            absl::StrCat("wrong accessor type: accessor ", p.indices, " has component type ", ct,
                         ", expected an unsigned integer"));
    }
    TR_ASSIGN_OR_RETURN(std::vector<double> idx,
                        Numbers(p.indices, TINYGLTF_TYPE_SCALAR, at + ".indices"));
    out.reserve(idx.size());
    for (size_t k = 0; k < idx.size(); ++k) {
      if (!(idx[k] < static_cast<double>(vertices)))
        return FileError(
            path_, at + ".indices",
            absl::StrCat("index ", idx[k], " at ", k, " out of range (", vertices, " vertices)"));
      out.push_back(static_cast<uint32_t>(idx[k]));
    }
    return out;
  }

  // Mesh `m`'s primitives as model meshes, read once however many nodes
  // name it.
  absl::Status ReadMesh(size_t m) {
    if (mesh_read_[m]) return absl::OkStatus();
    mesh_read_[m] = true;
    const tinygltf::Mesh& mesh = m_.meshes[m];
    for (size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
      const tinygltf::Primitive& p = mesh.primitives[pi];
      const std::string at = absl::StrCat("meshes[", m, "].primitives[", pi, "]");
      const int mode = p.mode < 0 ? TINYGLTF_MODE_TRIANGLES : p.mode;
      if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP &&
          mode != TINYGLTF_MODE_TRIANGLE_FAN) {
        out_.dropped.push_back(absl::StrCat(at, ": mode ", mode, " (points or lines)"));
        continue;
      }
      if (!p.targets.empty())
        out_.dropped.push_back(at + ": morph targets (the base shape is placed)");
      auto pos = p.attributes.find("POSITION");
      if (pos == p.attributes.end())
        return FileError(path_, at + ".attributes", "POSITION is required");
      TR_ASSIGN_OR_RETURN(std::vector<double> xyz,
                          Numbers(pos->second, TINYGLTF_TYPE_VEC3, at + ".attributes.POSITION"));
      const size_t nv = xyz.size() / 3;
      ModelMesh part;
      part.data.positions.reserve(nv);
      for (size_t i = 0; i < nv; ++i) {
        const Vec3 v(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
        if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
          return FileError(path_, at + ".attributes.POSITION",
                           absl::StrCat("vertex ", i, ": non-finite coordinate"));
        part.data.positions.push_back(v);
      }
      bool smooth = false;
      if (auto nrm = p.attributes.find("NORMAL"); nrm != p.attributes.end()) {
        TR_ASSIGN_OR_RETURN(std::vector<double> n,
                            Numbers(nrm->second, TINYGLTF_TYPE_VEC3, at + ".attributes.NORMAL"));
        if (n.size() != xyz.size())
          return FileError(path_, at + ".attributes.NORMAL",
                           absl::StrCat(n.size() / 3, " normals for ", nv, " vertices"));
        smooth = true;
        for (size_t i = 0; i < nv; ++i)
          part.data.normals.emplace_back(n[3 * i], n[3 * i + 1], n[3 * i + 2]);
      }
      std::vector<TexCoord> vertex_uvs;  // per position, where a map needs them
      if (const uint32_t mat =
              p.material >= 0 && static_cast<size_t>(p.material) < out_.materials.size()
                  ? static_cast<uint32_t>(p.material)
                  : kNoModelMaterial;
          mat != kNoModelMaterial && out_.materials[mat].HasMaps()) {
        auto uv = p.attributes.find("TEXCOORD_0");
        if (uv == p.attributes.end()) {
          out_.dropped.push_back(at + ": its material's maps (it has no TEXCOORD_0)");
        } else {
          TR_ASSIGN_OR_RETURN(std::vector<double> st, Numbers(uv->second, TINYGLTF_TYPE_VEC2,
                                                              at + ".attributes.TEXCOORD_0"));
          if (st.size() != 2 * nv)
            return FileError(
                path_, at + ".attributes.TEXCOORD_0",
                absl::StrCat(st.size() / 2, " texture coordinates for ", nv, " vertices"));
          vertex_uvs.reserve(nv);
          for (size_t i = 0; i < nv; ++i) {
            const TexCoord c{static_cast<float>(st[2 * i]), static_cast<float>(st[2 * i + 1])};
            if (!std::isfinite(c[0]) || !std::isfinite(c[1]))
              return FileError(path_, at + ".attributes.TEXCOORD_0",
                               absl::StrCat("vertex ", i, ": non-finite texture coordinate"));
            vertex_uvs.push_back(c);
          }
        }
      }
      TR_ASSIGN_OR_RETURN(std::vector<uint32_t> c, Corners(p, nv, at));
      auto add = [&](uint32_t a, uint32_t b, uint32_t d) {
        MeshTriangle t;
        t.v = {a, b, d};
        const auto finite = [&](uint32_t k) {
          const Vec3& q = part.data.normals[k];
          return std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z);
        };
        t.n = smooth && finite(a) && finite(b) && finite(d)
                  ? std::array<int32_t, 3>{static_cast<int32_t>(a), static_cast<int32_t>(b),
                                           static_cast<int32_t>(d)}
                  : std::array<int32_t, 3>{-1, -1, -1};
        part.data.triangles.push_back(t);
      };
      if (mode == TINYGLTF_MODE_TRIANGLES) {
        if (c.size() % 3 != 0)
          return FileError(path_, at,
                           absl::StrCat(c.size(), " corners: triangles need a multiple of 3"));
        for (size_t k = 0; k + 2 < c.size(); k += 3) add(c[k], c[k + 1], c[k + 2]);
      } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
        // glTF's order: triangle i is (v_i, v_{i+1+i%2}, v_{i+2-i%2}).
        for (size_t i = 0; i + 2 < c.size(); ++i) add(c[i], c[i + 1 + i % 2], c[i + 2 - i % 2]);
      } else {
        // Triangle i is (v_{i+1}, v_{i+2}, v_0).
        for (size_t i = 0; i + 2 < c.size(); ++i) add(c[i + 1], c[i + 2], c[0]);
      }
      uint32_t material;
      if (p.material >= 0) {
        TR_RETURN_IF_ERROR(
            InRange(p.material, m_.materials.size(), at + ".material", "material", "materials"));
        material = static_cast<uint32_t>(p.material);
      } else {
        material = DefaultMaterial();
      }
      part.material.assign(part.data.triangles.size(), material);
      if (!vertex_uvs.empty())
        for (const MeshTriangle& t : part.data.triangles)
          part.uvs.push_back({vertex_uvs[t.v[0]], vertex_uvs[t.v[1]], vertex_uvs[t.v[2]]});
      mesh_parts_[m].push_back(static_cast<uint32_t>(out_.meshes.size()));
      out_.meshes.push_back(std::move(part));
    }
    return absl::OkStatus();
  }

  // glTF's default material (base colour 1, metallic 1, roughness 1), made
  // when a primitive first needs it.
  uint32_t DefaultMaterial() {
    if (default_material_ < 0) {
      Material d;
      d.name = "glTF default";
      d.diffuse = Vec3(1);
      d.shininess = 0;
      default_material_ = static_cast<int64_t>(out_.materials.size());
      out_.materials.push_back(d);
    }
    return static_cast<uint32_t>(default_material_);
  }

  const std::string& path_;
  const tinygltf::Model& m_;
  const SideFileResolver& resolve_;
  const ModelReadOptions& options_;
  Model& out_;
  // glTF texture index -> Model::textures index, for those read so far.
  std::map<int, uint32_t> texture_of_;
  std::string root_path_;
  std::vector<std::vector<uint32_t>> mesh_parts_;
  std::vector<bool> mesh_read_, on_path_;
  size_t visits_ = 0;
  int64_t default_material_ = -1;
};

absl::StatusOr<Model> LoadGltf(const std::string& path, const SideFileResolver& resolve,
                               const ModelReadOptions& options) {
  TR_ASSIGN_OR_RETURN(std::string bytes, ReadWhole(path));
  TR_ASSIGN_OR_RETURN(std::string json_text, GltfJsonText(path, bytes));
  GltfFiles files;
  files.resolve = &resolve;
  TR_ASSIGN_OR_RETURN(GltfSideFiles side, GltfSideFileNames(path, json_text));
  for (std::string& b : side.buffers) {
    // A missing buffer named as such, where tinygltf would say only "File not found".
    const std::string name = GltfFiles::Name(b);
    absl::StatusOr<std::string> where = resolve(name);
    if (!where.ok())
      return absl::Status(where.status().code(),
                          absl::StrCat(path, ": buffer '", b, "': ", where.status().message()));
    if (!std::filesystem::exists(*where))
      return absl::NotFoundError(
          absl::StrCat(path, ": missing buffer file '", b, "' (looked for ", *where, ")"));
    files.buffers.insert(name);
  }
  tinygltf::TinyGLTF loader;
  loader.SetFsCallbacks(
      {&GltfFiles::Exists, &GltfFiles::Expand, &GltfFiles::Read, &GltfFiles::Write, &files});
  loader.SetImageLoader(&KeepEncodedImage, nullptr);
  tinygltf::Model m;
  std::string err, warn;
  const bool ok = IsGlb(path)
                      ? loader.LoadBinaryFromMemory(
                            &m, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                            static_cast<unsigned int>(bytes.size()), "")
                      : loader.LoadASCIIFromString(&m, &err, &warn, bytes.data(),
                                                   static_cast<unsigned int>(bytes.size()), "");
  if (!files.status.ok())
    return absl::Status(files.status.code(), absl::StrCat(path, ": ", files.status.message()));
  if (!ok) {
    std::string what(absl::StripAsciiWhitespace(err));
    absl::StrReplaceAll({{"\n", "; "}}, &what);
    return FileError(path, "",
                     absl::StrCat("malformed glTF: ", what.empty() ? "unreadable" : what));
  }
  Model out;
  GltfReader reader(path, m, resolve, options, out);
  TR_RETURN_IF_ERROR(reader.Read());
  return out;
}

absl::StatusOr<Model> LoadObjModel(const std::string& path, const SideFileResolver& resolve,
                                   const ModelReadOptions& options) {
  ObjMaterials mtl;
  TR_ASSIGN_OR_RETURN(MeshData mesh, LoadObjWithMaterials(path, resolve, mtl));
  Model out;
  std::map<std::string, uint32_t> texture_of;  // image name -> out.textures index
  for (const MtlMaterial& m : mtl.materials) {
    for (const auto& [what, c] : {std::pair{"Kd", m.kd}, std::pair{"Ks", m.ks},
                                  std::pair{"Ke", m.ke}, std::pair{"Tf", m.tf}})
      for (int k = 0; k < 3; ++k)
        if (!(c[k] >= 0) || !std::isfinite(c[k]))
          return FileError(path, absl::StrCat("material '", m.name, "'"),
                           absl::StrCat(what, " components must be >= 0"));
    if (!(m.ns >= 0) || !std::isfinite(m.ns))
      return FileError(path, absl::StrCat("material '", m.name, "'"), "Ns must be >= 0");
    if (!(m.ni >= 0) || !std::isfinite(m.ni))
      return FileError(path, absl::StrCat("material '", m.name, "'"), "Ni must be > 0");
    if (!(m.d >= 0 && m.d <= 1))
      return FileError(path, absl::StrCat("material '", m.name, "'"), "d must be in 0..1");
    out.materials.push_back(MaterialFromMtl(m));
    // Its maps, each image read once however many materials name it;
    // MTL's default is to repeat.
    for (const auto& [file, map] : {std::pair{&m.map_kd, &out.materials.back().base_map},
                                    std::pair{&m.map_ke, &out.materials.back().emission_map}}) {
      if (file->empty() || !options.maps) continue;
      const std::string at = absl::StrCat("material '", m.name, "'");
      if (auto it = texture_of.find(*file); it != texture_of.end()) {
        *map = it->second;
        continue;
      }
      Texture t;
      t.name = absl::StrCat(std::filesystem::path(path).filename().string(), "#", *file);
      TR_ASSIGN_OR_RETURN(const std::string bytes, ReadImageFile(path, at, *file, resolve));
      TR_RETURN_IF_ERROR(DecodeTextureInto(path, at, bytes, t));
      TR_RETURN_IF_ERROR(CheckTextureBytes(path, at, out.textures, t));
      *map = static_cast<uint32_t>(out.textures.size());
      texture_of[*file] = *map;
      out.textures.push_back(std::make_shared<const Texture>(std::move(t)));
    }
    out.materials.back().base_map_diffuse_only = true;
    if (m.ni == 0)
      out.dropped.push_back(absl::StrCat("material '", m.name, "': Ni 0, read as not set (ior ",
                                         out.materials.back().ior, ")"));
  }
  ModelMesh part;
  part.material.reserve(mesh.triangles.size());
  for (int32_t id : mtl.triangle_material)
    part.material.push_back(id < 0 ? kNoModelMaterial : static_cast<uint32_t>(id));
  part.uvs = std::move(mtl.triangle_uv);
  part.data = std::move(mesh);
  out.meshes.push_back(std::move(part));
  out.instances.push_back({0, glm::dmat4(1.0)});
  return out;
}

}  // namespace

bool IsModelFile(const std::string& name) {
  const std::string lower = absl::AsciiStrToLower(name);
  return absl::EndsWith(lower, ".gltf") || absl::EndsWith(lower, ".glb") ||
         absl::EndsWith(lower, ".obj");
}

absl::StatusOr<Model> LoadModel(const std::string& path, const SideFileResolver& resolve,
                                const ModelReadOptions& options) {
  const std::string lower = absl::AsciiStrToLower(path);
  if (absl::EndsWith(lower, ".obj")) return LoadObjModel(path, resolve, options);
  if (absl::EndsWith(lower, ".gltf") || absl::EndsWith(lower, ".glb"))
    return LoadGltf(path, resolve, options);
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": unsupported model format (expected .gltf, .glb or .obj)"));
}

absl::StatusOr<std::vector<std::string>> ModelSideFiles(const std::string& path) {
  if (absl::EndsWith(absl::AsciiStrToLower(path), ".obj")) {
    TR_ASSIGN_OR_RETURN(std::vector<std::string> all, ObjMaterialFiles(path));
    // The images their maps name, read beside the model as the loader reads them.
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    const size_t mtls = all.size();
    for (size_t k = 0; k < mtls; ++k) {
      absl::StatusOr<std::vector<std::string>> maps = MtlMapFiles((dir / all[k]).string());
      if (!maps.ok()) continue;  // a missing MTL is the loader's to report
      for (std::string& i : *maps)
        if (std::find(all.begin(), all.end(), i) == all.end()) all.push_back(std::move(i));
    }
    return all;
  }
  TR_ASSIGN_OR_RETURN(std::string bytes, ReadWhole(path));
  TR_ASSIGN_OR_RETURN(std::string json_text, GltfJsonText(path, bytes));
  TR_ASSIGN_OR_RETURN(GltfSideFiles side, GltfSideFileNames(path, json_text));
  std::vector<std::string> all = std::move(side.buffers);
  for (std::string& i : side.images)
    if (std::find(all.begin(), all.end(), i) == all.end()) all.push_back(std::move(i));
  return all;
}

Material MaterialFromMtl(const MtlMaterial& m) {
  Material out;
  out.name = m.name;
  out.diffuse = m.kd;
  out.emission = m.ke;
  const int illum = m.illum;
  const bool highlight = illum >= 2;
  const bool traced_reflection = illum >= 3 && illum <= 7;
  const bool refraction = illum == 4 || illum == 6 || illum == 7 || illum == 9;
  out.specular = highlight ? m.ks : Vec3(0);
  out.shininess = m.ns;
  out.reflect = traced_reflection ? m.ks : Vec3(0);
  out.transmit = refraction ? m.tf * (1 - m.d) : Vec3(0);
  out.fresnel = illum == 5 || illum == 7;
  // Ni 0 is what many exporters write for "not set": the format's default.
  out.ior = m.ni == 0 ? Material().ior : m.ni;
  return out;
}

absl::StatusOr<std::string> SideFileName(const std::string& model_name, const std::string& uri) {
  const std::filesystem::path u(uri);
  if (uri.empty() || u.is_absolute())
    return absl::InvalidArgumentError(
        absl::StrCat("side file '", uri, "': must be a relative name"));
  const std::filesystem::path joined =
      (std::filesystem::path(model_name).parent_path() / u).lexically_normal();
  const std::string name = joined.string();
  if (name.empty() || name == "." || absl::StartsWith(name, ".."))
    return absl::InvalidArgumentError(
        absl::StrCat("side file '", uri, "': leaves the scene's folder"));
  return name;
}

}  // namespace treeray
