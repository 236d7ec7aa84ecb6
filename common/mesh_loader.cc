#include "common/mesh_loader.h"

#include <assimp/scene.h>
#include <tiny_obj_loader.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "common/status_macros.h"

namespace treeray {
namespace {

// What a PLY header declares. Only the header lines are read here: they
// tell how many vertices and faces the body must hold, so that a file that
// assimp reads short (truncated) is reported instead of silently cut.
struct PlyHeader {
  size_t vertices = 0;
  size_t faces = 0;
  bool has_face_list = false;
  bool ascii = false;
  bool big_endian = false;
  // Elements in header order (ASCII: one line each), with whether each of
  // their properties is a list (a count, then that many values).
  struct Element {
    std::string name;
    size_t count = 0;
    std::vector<bool> is_list;
    // Binary bodies: each property's name and byte sizes (for a list, of
    // its count and of each item); 0 = a type PLY does not define.
    struct Property {
      std::string name;
      std::string type, count_type;
    };
    std::vector<Property> props;
  };
  std::vector<Element> elements;
  std::streampos body_start = 0;
};

absl::StatusOr<PlyHeader> ReadPlyHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open mesh file"));
  PlyHeader h;
  std::string line, current;
  std::getline(in, line);
  if (absl::StripAsciiWhitespace(line) != "ply")
    return absl::InvalidArgumentError(absl::StrCat(path, ":1: not a PLY file (no 'ply' magic)"));
  for (int lineno = 2; std::getline(in, line); ++lineno) {
    std::vector<std::string> tok =
        absl::StrSplit(absl::StripAsciiWhitespace(line), ' ', absl::SkipEmpty());
    if (tok.empty()) continue;
    if (tok[0] == "end_header") {
      h.body_start = in.tellg();
      return h;
    }
    if (tok[0] == "format" && tok.size() >= 2) {
      h.ascii = tok[1] == "ascii";
      h.big_endian = tok[1] == "binary_big_endian";
    }
    if (tok[0] == "element" && tok.size() == 3) {
      current = tok[1];
      size_t count = 0;
      if (!absl::SimpleAtoi(tok[2], &count))
        return absl::InvalidArgumentError(
            absl::StrCat(path, ":", lineno, ": bad element count '", tok[2], "'"));
      h.elements.push_back({current, count, {}, {}});
      if (current == "vertex") h.vertices = count;
      if (current == "face") h.faces = count;
    } else if (tok[0] == "property" && !h.elements.empty()) {
      h.elements.back().is_list.push_back(tok.size() >= 2 && tok[1] == "list");
      if (tok.size() == 3)
        h.elements.back().props.push_back({tok[2], tok[1], ""});
      else if (tok.size() == 5 && tok[1] == "list")
        h.elements.back().props.push_back({tok[4], tok[3], tok[2]});
      else
        h.elements.back().props.push_back({"", "", ""});
      if (current == "face" && tok.size() == 5 && tok[1] == "list" &&
          (tok[4] == "vertex_indices" || tok[4] == "vertex_index"))
        h.has_face_list = true;
    }
    if (lineno > 10000) break;
  }
  return absl::InvalidArgumentError(absl::StrCat(path, ": PLY header has no end_header"));
}

// assimp fills a short ASCII body with copies instead of failing, and
// reads a list whose count disagrees with its values across line ends, so
// every line is checked against the header: one line per element, with
// one value per scalar property and a count plus that many per list.
absl::Status CheckAsciiPly(const std::string& path, const PlyHeader& h) {
  std::ifstream in(path, std::ios::binary);
  in.seekg(h.body_start);
  std::string line;
  for (const PlyHeader::Element& el : h.elements) {
    for (size_t i = 0; i < el.count; ++i) {
      do {
        if (!std::getline(in, line))
          return absl::InvalidArgumentError(absl::StrCat(path, ": truncated file: ", el.name, " ",
                                                         i + 1, " of ", el.count, " is missing"));
      } while (absl::StripAsciiWhitespace(line).empty());
      const std::vector<absl::string_view> tok = absl::StrSplit(
          absl::StripAsciiWhitespace(line), absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
      size_t at = 0;
      for (bool list : el.is_list) {
        if (!list) {
          ++at;
          continue;
        }
        size_t n = 0;
        if (at >= tok.size() || !absl::SimpleAtoi(tok[at], &n))
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": ", el.name, " ", i + 1, ": bad list count"));
        at += 1 + n;
        if (at > tok.size())
          return absl::InvalidArgumentError(absl::StrCat(path, ": ", el.name, " ", i + 1,
                                                         ": list of ", n, " values has only ",
                                                         tok.size() - (at - n), " on its line"));
      }
      if (at != tok.size())
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": ", el.name, " ", i + 1, ": ", tok.size(),
                         " values on its line, the header declares ", at));
    }
  }
  return absl::OkStatus();
}

// One index of an OBJ face corner ("v", "v/vt", "v//vn", "v/vt/vn"):
// counted from 1, or from the end of what is defined so far when negative.
// Empty means absent; anything else must name a statement of its kind.
absl::Status CheckObjIndex(absl::string_view text, const char* kind, size_t so_far, size_t total,
                           const std::string& where) {
  if (text.empty()) return absl::OkStatus();
  long long i = 0;
  if (!absl::SimpleAtoi(text, &i) || i == 0)
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": '", text, "' is not a ", kind, " index"));
  const bool ok = i > 0 ? static_cast<size_t>(i) <= total : static_cast<size_t>(-i) <= so_far;
  if (!ok)
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", kind, " index ", i,
                                                   " out of range (", i > 0 ? total : so_far, " ",
                                                   kind, " statements)"));
  return absl::OkStatus();
}

// tinyobjloader reads "nan" as 0, drops faces of fewer than three vertices
// with a warning that has no position, and takes normal and texture
// indices beyond the file's vn and vt statements as absent, so v and f
// statements are checked line by line first to name the vertex or face
// (counted from 1).
absl::Status CheckObjStatements(const std::string& path) {
  std::string line;
  size_t total_v = 0, total_vt = 0, total_vn = 0;
  {
    std::ifstream in(path, std::ios::binary);
    while (std::getline(in, line)) {
      const absl::string_view s = absl::StripLeadingAsciiWhitespace(line);
      if (absl::StartsWith(s, "v ") || absl::StartsWith(s, "v\t")) ++total_v;
      if (absl::StartsWith(s, "vt ") || absl::StartsWith(s, "vt\t")) ++total_vt;
      if (absl::StartsWith(s, "vn ") || absl::StartsWith(s, "vn\t")) ++total_vn;
    }
  }
  std::ifstream in(path, std::ios::binary);
  size_t vertices = 0, texcoords = 0, normals = 0, faces = 0;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    std::vector<absl::string_view> tok =
        absl::StrSplit(absl::StripAsciiWhitespace(line), absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (tok.empty()) continue;
    if (tok[0] == "v") {
      ++vertices;
      if (tok.size() < 4)
        return absl::InvalidArgumentError(absl::StrCat(path, ":", lineno, ": vertex ", vertices,
                                                       " has fewer than 3 coordinates"));
      for (int k = 1; k <= 3; ++k) {
        double d = 0;
        if (!absl::SimpleAtod(tok[k], &d) || !std::isfinite(d))
          return absl::InvalidArgumentError(absl::StrCat(path, ":", lineno, ": vertex ", vertices,
                                                         ": non-finite coordinate '", tok[k], "'"));
      }
    } else if (tok[0] == "vt") {
      ++texcoords;
    } else if (tok[0] == "vn") {
      ++normals;
    } else if (tok[0] == "f") {
      ++faces;
      if (tok.size() < 4)
        return absl::InvalidArgumentError(absl::StrCat(path, ":", lineno, ": face ", faces, " has ",
                                                       tok.size() - 1,
                                                       " vertices; a face needs at least three"));
      const std::string where = absl::StrCat(path, ":", lineno, ": face ", faces);
      for (size_t k = 1; k < tok.size(); ++k) {
        const std::vector<absl::string_view> part = absl::StrSplit(tok[k], '/');
        if (part.size() > 3 || part[0].empty())
          return absl::InvalidArgumentError(
              absl::StrCat(where, ": '", tok[k], "' is not a face corner"));
        if (auto st = CheckObjIndex(part[0], "vertex", vertices, total_v, where); !st.ok())
          return st;
        if (part.size() > 1)
          if (auto st = CheckObjIndex(part[1], "texture coordinate", texcoords, total_vt, where);
              !st.ok())
            return st;
        if (part.size() > 2)
          if (auto st = CheckObjIndex(part[2], "normal", normals, total_vn, where); !st.ok())
            return st;
      }
    }
  }
  return absl::OkStatus();
}

absl::Status AddFan(const std::string& path, size_t face_number, const std::vector<uint32_t>& v,
                    const std::vector<int32_t>& n, std::vector<MeshTriangle>& out) {
  if (v.size() < 3)
    return absl::InvalidArgumentError(absl::StrCat(path, ": face ", face_number, " has ", v.size(),
                                                   " vertices; a face needs at least three"));
  const bool smooth = n.size() == v.size();
  for (size_t k = 1; k + 1 < v.size(); ++k) {
    MeshTriangle t;
    t.v = {v[0], v[k], v[k + 1]};
    t.n =
        smooth ? std::array<int32_t, 3>{n[0], n[k], n[k + 1]} : std::array<int32_t, 3>{-1, -1, -1};
    out.push_back(t);
  }
  return absl::OkStatus();
}

// PLY's scalar types by name, with their sizes; 0 = unknown.
int PlyTypeSize(const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "int32" || t == "uint32" || t == "float" || t == "float32")
    return 4;
  if (t == "double" || t == "float64") return 8;
  return 0;
}

// Reads a binary body in 1 MiB blocks: the file is never held whole.
class BlockReader {
 public:
  explicit BlockReader(const std::string& path) : in_(path, std::ios::binary) {}
  bool ok() const { return static_cast<bool>(in_); }
  void Seek(std::streampos at) {
    in_.seekg(at);
    begin_ = end_ = 0;
  }
  // The next n bytes (n <= kBlock), or nullptr at the end of the file.
  const char* Take(size_t n) {
    if (end_ - begin_ < n) {
      std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
      end_ -= begin_;
      begin_ = 0;
      in_.read(buf_.data() + end_, static_cast<std::streamsize>(buf_.size() - end_));
      end_ += static_cast<size_t>(in_.gcount());
      if (end_ < n) return nullptr;
    }
    const char* p = buf_.data() + begin_;
    begin_ += n;
    return p;
  }
  static constexpr size_t kBlock = 1 << 20;

 private:
  std::ifstream in_;
  std::vector<char> buf_ = std::vector<char>(kBlock);
  size_t begin_ = 0, end_ = 0;
};

// PLY's scalar types, decided once per property (not per value).
enum class PlyType : uint8_t { kI8, kU8, kI16, kU16, kI32, kU32, kF32, kF64 };
PlyType PlyTypeOf(const std::string& t, int size) {
  const bool u = t[0] == 'u';
  if (size == 1) return u ? PlyType::kU8 : PlyType::kI8;
  if (size == 2) return u ? PlyType::kU16 : PlyType::kI16;
  if (size == 8) return PlyType::kF64;
  if (t[0] == 'f') return PlyType::kF32;
  return u ? PlyType::kU32 : PlyType::kI32;
}

// One scalar of type `t` (size `size`) at p, as a double.
double PlyValue(const char* p, PlyType t, int size, bool swap) {
  char b[8];
  std::memcpy(b, p, size);
  if (swap) std::reverse(b, b + size);
  auto get = [&b](auto v) {
    std::memcpy(&v, b, sizeof v);
    return static_cast<double>(v);
  };
  switch (t) {
    case PlyType::kI8:
      return get(int8_t{});
    case PlyType::kU8:
      return get(uint8_t{});
    case PlyType::kI16:
      return get(int16_t{});
    case PlyType::kU16:
      return get(uint16_t{});
    case PlyType::kI32:
      return get(int32_t{});
    case PlyType::kU32:
      return get(uint32_t{});
    case PlyType::kF32:
      return get(float{});
    case PlyType::kF64:
      return get(double{});
  }
  return 0;
}

// The values of one PLY record at a time, from a binary body (each
// property's bytes) or an ASCII one (one line per record, one token per
// value): the reader below takes both alike.
class PlyRecords {
 public:
  PlyRecords(const std::string& path, const PlyHeader& h)
      : ascii_(h.ascii),
        swap_(h.big_endian != (std::endian::native == std::endian::big)),
        bin_(path),
        text_(path, std::ios::binary) {
    bin_.Seek(h.body_start);
    text_.seekg(h.body_start);
  }
  bool ok() const { return ascii_ ? static_cast<bool>(text_) : bin_.ok(); }
  // Starts the next record (an ASCII line); false at the end.
  bool Begin() {
    if (!ascii_) return true;
    do {
      if (!std::getline(text_, line_)) return false;
    } while (absl::StripAsciiWhitespace(line_).empty());
    tokens_ = absl::StrSplit(absl::StripAsciiWhitespace(line_), absl::ByAnyChar(" \t\r"),
                             absl::SkipEmpty());
    at_ = 0;
    return true;
  }
  // The next value, as the property's type holds it; nullopt at the end
  // of the data (binary) or of the line (ASCII: `short_line` set).
  std::optional<double> Next(PlyType kind, int size, bool* short_line, absl::Status* bad) {
    if (!ascii_) {
      const char* p = bin_.Take(static_cast<size_t>(size));
      if (p == nullptr) return std::nullopt;
      return PlyValue(p, kind, size, swap_);
    }
    if (at_ >= tokens_.size()) {
      *short_line = true;
      return std::nullopt;
    }
    const absl::string_view t = tokens_[at_++];
    if (kind == PlyType::kF32) {
      float f = 0;  // rounded once, as a float property is
      if (absl::SimpleAtof(t, &f)) return static_cast<double>(f);
    } else {
      double d = 0;
      if (absl::SimpleAtod(t, &d)) return d;
    }
    *bad = absl::InvalidArgumentError(absl::StrCat("'", t, "' is not a number"));
    return std::nullopt;
  }
  // ASCII: values left on the record's line (the header declares fewer).
  size_t Left() const { return ascii_ ? tokens_.size() - at_ : 0; }
  size_t OnLine() const { return tokens_.size(); }

 private:
  const bool ascii_, swap_;
  BlockReader bin_;
  std::ifstream text_;
  std::string line_;
  std::vector<absl::string_view> tokens_;
  size_t at_ = 0;
};

// How a PLY body's records are laid out: each element's fields, which
// are the vertex coordinates, normals and face lists we read.
struct PlyField {
  int size = 0, count_size = 0;
  PlyType kind = PlyType::kU8, count_kind = PlyType::kU8;
  int role = -1;  // vertex: 0..5 = x y z nx ny nz; face: 6 = the index list
};
struct PlyLayout {
  std::vector<std::vector<PlyField>> layout;  // per element
  int vertex_el = -1, face_el = -1;
  bool have[7] = {};
  bool single = true;  // every vertex coordinate is exactly a float
  bool normals() const { return have[3] && have[4] && have[5]; }
};

absl::StatusOr<PlyLayout> LayOutPly(const std::string& path, const PlyHeader& h) {
  PlyLayout out;
  std::vector<std::vector<PlyField>>& layout = out.layout;
  int& vertex_el = out.vertex_el;
  int& face_el = out.face_el;
  bool* have = out.have;
  bool& single = out.single;
  for (size_t e = 0; e < h.elements.size(); ++e) {
    const PlyHeader::Element& el = h.elements[e];
    const bool is_vertex = el.name == "vertex" && vertex_el < 0,
               is_face = el.name == "face" && face_el < 0;
    if (is_vertex) vertex_el = static_cast<int>(e);
    if (is_face) face_el = static_cast<int>(e);
    std::vector<PlyField> fields;
    for (const PlyHeader::Element::Property& p : el.props) {
      PlyField f;
      f.size = PlyTypeSize(p.type);
      if (f.size == 0)
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": element ", el.name, ": property '", p.name,
                         "' has a type PLY does not define ('", p.type, "')"));
      f.kind = PlyTypeOf(p.type, f.size);
      if (!p.count_type.empty()) {
        f.count_size = PlyTypeSize(p.count_type);
        if (f.count_size == 0)
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": element ", el.name, ": list '", p.name,
                           "' has a count type PLY does not define ('", p.count_type, "')"));
        f.count_kind = PlyTypeOf(p.count_type, f.count_size);
      }
      static const char* kNames[] = {"x", "y", "z", "nx", "ny", "nz"};
      if (is_vertex && p.count_type.empty())
        for (int r = 0; r < 6; ++r)
          if (p.name == kNames[r]) f.role = r;
      if (is_face && !p.count_type.empty() &&
          (p.name == "vertex_indices" || p.name == "vertex_index"))
        f.role = 6;
      if (f.role >= 0) {
        if (have[f.role])
          return absl::InvalidArgumentError(absl::StrCat(
              path, ": element ", el.name, ": property '", p.name, "' is declared twice"));
        have[f.role] = true;
        // floats, and the integers of at most 16 bits that a float holds
        if (f.role < 6 && !(f.kind == PlyType::kF32) && f.size > 2) single = false;
      }
      fields.push_back(f);
    }
    layout.push_back(std::move(fields));
  }
  if (vertex_el < 0 || !have[0] || !have[1] || !have[2])
    return absl::InvalidArgumentError(absl::StrCat(path, ": no vertex element with x, y and z"));
  if (face_el >= 0 && !have[6])
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": the face element has no vertex_indices list"));
  if (face_el >= 0 && face_el < vertex_el)
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": faces come before the vertices they name"));
  return out;
}

// The counts are the file's word: before anything is reserved, each
// element's records must fit in the bytes the body has.
absl::Status CheckPlyCounts(const std::string& path, const PlyHeader& h, const PlyLayout& lay) {
  const std::vector<std::vector<PlyField>>& layout = lay.layout;
  // A record takes
  // at least its scalars and its lists' counts; in ASCII two bytes each,
  // a digit and a separator), and a record takes some.
  std::error_code ec;
  const uint64_t file_size = std::filesystem::file_size(path, ec);
  if (ec) return absl::NotFoundError(absl::StrCat(path, ": cannot open mesh file"));
  const uint64_t body =
      file_size - std::min<uint64_t>(file_size, static_cast<uint64_t>(h.body_start));
  uint64_t needed = 0;
  for (size_t e = 0; e < h.elements.size(); ++e) {
    uint64_t least = 0;
    for (const PlyField& f : layout[e])
      least += h.ascii ? 2 : f.count_size > 0 ? f.count_size : f.size;
    if (least == 0 && h.elements[e].count > 0)
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": element ", h.elements[e].name, " has records but no properties"));
    if (least > 0 && h.elements[e].count > (body - std::min(body, needed)) / least)
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": truncated file: header declares ", h.elements[e].count, " ", h.elements[e].name,
          " records, more than the file's ", body, " body bytes can hold"));
    needed += least * h.elements[e].count;
  }
  return absl::OkStatus();
}

// The body's records, read one by one into the mesh's vertices and, in
// blocks, its triangles.
class PlyBody {
 public:
  PlyBody(const std::string& path, const PlyHeader& h, const PlyLayout& lay,
          const MeshBlockFn& block)
      : path_(path), h_(h), lay_(lay), block_(block), in_(path, h) {}

  absl::Status Read() {
    const std::string& path = path_;
    if (!in_.ok()) return absl::NotFoundError(absl::StrCat(path, ": cannot open mesh file"));
    const size_t vertex_count = h_.elements[lay_.vertex_el].count;
    verts_.Reset(lay_.single, vertex_count, lay_.normals() ? vertex_count : 0);
    finite_.reserve(vertex_count);
    if (lay_.normals()) normal_finite_.reserve(vertex_count);
    tris_.reserve(kTrianglesPerBlock + 64);
    for (size_t e = 0; e < h_.elements.size(); ++e)
      for (size_t i = 0; i < h_.elements[e].count; ++i)
        if (absl::Status st = Record(e, i); !st.ok()) return st;
    // At least one block, as for a mesh read whole: a mesh with no faces
    // still gives its vertices.
    if (!tris_.empty() || !gave_a_block_) return block_(verts_, tris_);
    return absl::OkStatus();
  }

 private:
  // Faces go out in blocks: a mesh's triangles are never held whole.
  static constexpr size_t kTrianglesPerBlock = 1 << 16;

  absl::Status missing(const std::string& el, size_t i, size_t count) const {
    return absl::InvalidArgumentError(absl::StrCat(
        path_, ": truncated file: header declares ", count, " ",
        el == "vertex" ? "vertices" : el + "s", " but ", el, " ", i + 1, " is missing"));
  }

  // Record i of element e.
  absl::Status Record(size_t e, size_t i) {
    const std::string& path = path_;
    const PlyHeader::Element& el = h_.elements[e];
    const std::vector<PlyField>& fields = lay_.layout[e];
    const int vertex_el = lay_.vertex_el, face_el = lay_.face_el;
    const bool normals = lay_.normals();
    PlyRecords& in = in_;
    std::vector<uint32_t>& v = v_;
    std::vector<int32_t>& n = n_;
    double* vals = vals_;
    std::vector<bool>& finite = finite_;
    std::vector<bool>& normal_finite = normal_finite_;
    size_t& vertices_read = vertices_read_;
    MeshVertices& verts = verts_;
    std::vector<MeshTriangle>& tris = tris_;
    bool& gave_a_block = gave_a_block_;
    const MeshBlockFn& block = block_;
    if (!in.Begin()) return missing(el.name, i, el.count);
    const std::string where = absl::StrCat(path, ": ", el.name, " ", i + 1);
    bool short_line = false;
    absl::Status bad;
    // What a value that is not there means: the end of a binary body,
    // a short ASCII line, or a token that is no number.
    auto absent = [&]() -> absl::Status {
      if (!bad.ok()) return absl::InvalidArgumentError(absl::StrCat(where, ": ", bad.message()));
      if (short_line)
        return absl::InvalidArgumentError(absl::StrCat(
            where, ": ", in.OnLine(), " values on its line, fewer than the header declares"));
      return missing(el.name, i, el.count);
    };
    v.clear();
    for (const PlyField& f : fields) {
      if (f.count_size == 0) {
        const std::optional<double> x = in.Next(f.kind, f.size, &short_line, &bad);
        if (!x) return absent();
        if (f.role >= 0 && static_cast<int>(e) == vertex_el) vals[f.role] = *x;
        continue;
      }
      const std::optional<double> count = in.Next(f.count_kind, f.count_size, &short_line, &bad);
      if (!count) return absent();
      if (!(*count >= 0) || *count > 1e6 || *count != std::floor(*count))
        return absl::InvalidArgumentError(absl::StrCat(where, ": bad list count ", *count));
      for (size_t k = 0; k < static_cast<size_t>(*count); ++k) {
        const std::optional<double> idx = in.Next(f.kind, f.size, &short_line, &bad);
        if (!idx) return absent();
        if (f.role != 6 || static_cast<int>(e) != face_el) continue;
        if (!(*idx >= 0) || *idx >= static_cast<double>(vertices_read) || *idx != std::floor(*idx))
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": face ", i + 1, ": vertex index out of range"));
        v.push_back(static_cast<uint32_t>(*idx));
      }
    }
    if (in.Left() > 0)
      return absl::InvalidArgumentError(absl::StrCat(where, ": ", in.OnLine(),
                                                     " values on its line, the header declares ",
                                                     in.OnLine() - in.Left()));
    if (static_cast<int>(e) == vertex_el) {
      const Vec3 p(vals[0], vals[1], vals[2]);
      verts.AddPosition(p);
      ++vertices_read;
      finite.push_back(IsFinite(p));
      if (normals) {
        const Vec3 q(vals[3], vals[4], vals[5]);
        verts.AddNormal(q);
        normal_finite.push_back(IsFinite(q));
      }
      std::fill(vals, vals + 6, 0.0);
    } else if (static_cast<int>(e) == face_el) {
      n.clear();
      for (uint32_t k : v) {
        if (!finite[k])
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": face ", i + 1, ": non-finite vertex coordinate"));
        if (normals && normal_finite[k]) n.push_back(static_cast<int32_t>(k));
      }
      if (auto st = AddFan(path, i + 1, v, n, tris); !st.ok()) return st;
      if (tris.size() >= kTrianglesPerBlock) {
        if (auto st = block(verts, tris); !st.ok()) return st;
        tris.clear();
        gave_a_block = true;
      }
    }
    return absl::OkStatus();
  }

  const std::string& path_;
  const PlyHeader& h_;
  const PlyLayout& lay_;
  const MeshBlockFn& block_;
  PlyRecords in_;
  MeshVertices verts_;
  std::vector<bool> finite_, normal_finite_;  // per vertex
  std::vector<MeshTriangle> tris_;
  bool gave_a_block_ = false;
  std::vector<uint32_t> v_;
  std::vector<int32_t> n_;
  double vals_[6] = {};
  size_t vertices_read_ = 0;  // what face indices must stay below
};

// A PLY body read directly, ASCII or binary, either byte order: vertex
// x, y, z (and nx, ny, nz when all three are there) of the first "vertex"
// element and the vertex lists of the first "face" element, in file order,
// every other element and property skipped; triangles go to `block` as
// they are read. Indices in range, referenced vertices finite, faces of
// three or more vertices fanned from their first, a short file an error
// naming what is missing. Every body is read here: nothing of an upload
// reaches a third-party parser.
absl::Status StreamPly(const std::string& path, const PlyHeader& h, const MeshBlockFn& block) {
  TR_ASSIGN_OR_RETURN(const PlyLayout lay, LayOutPly(path, h));
  TR_RETURN_IF_ERROR(CheckPlyCounts(path, h, lay));
  return PlyBody(path, h, lay, block).Read();
}

}  // namespace

absl::StatusOr<MeshData> LoadPlyWithAssimp(const std::string& path) {
  auto header = ReadPlyHeader(path);
  if (!header.ok()) return header.status();
  if (header->ascii) {
    if (auto st = CheckAsciiPly(path, *header); !st.ok()) return st;
  }
  Assimp::Importer importer;
  // No post-processing: faces stay in file order and are not re-indexed.
  const aiScene* scene = importer.ReadFile(path, 0);
  if (scene == nullptr)
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": malformed PLY: ", importer.GetErrorString()));
  MeshData out;
  out.triangles.reserve(header->faces);
  size_t faces_read = 0;
  std::vector<uint32_t> v;
  std::vector<int32_t> n;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    const uint32_t base = static_cast<uint32_t>(out.positions.size());
    bool normals = mesh->HasNormals();
    for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
      const aiVector3D& p = mesh->mVertices[i];
      out.positions.emplace_back(p.x, p.y, p.z);
      if (normals) {
        const aiVector3D& q = mesh->mNormals[i];
        out.normals.emplace_back(q.x, q.y, q.z);
      }
    }
    if (!normals) out.normals.resize(out.positions.size(), Vec3(0));
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      ++faces_read;
      v.clear();
      n.clear();
      for (unsigned k = 0; k < face.mNumIndices; ++k) {
        const unsigned idx = face.mIndices[k];
        if (idx >= mesh->mNumVertices)
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": face ", faces_read, ": vertex index out of range"));
        if (!IsFinite(out.positions[base + idx]))
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": face ", faces_read, ": non-finite vertex coordinate"));
        v.push_back(base + idx);
        if (normals && IsFinite(out.normals[base + idx]))
          n.push_back(static_cast<int32_t>(base + idx));
      }
      if (auto st = AddFan(path, faces_read, v, n, out.triangles); !st.ok()) return st;
    }
  }
  if (header->has_face_list && faces_read < header->faces)
    return absl::InvalidArgumentError(absl::StrCat(path, ": truncated file: header declares ",
                                                   header->faces, " faces but face ",
                                                   faces_read + 1, " is missing"));
  return out;
}

namespace {

// Reads an OBJ's `mtllib` files where `resolve_` says: a missing one is an
// error naming it, where tinyobjloader would only warn and leave faces
// without their material.
class ResolvedMtlReader final : public tinyobj::MaterialReader {
 public:
  ResolvedMtlReader(const std::string& obj_path, const SideFileResolver& resolve)
      : obj_path_(obj_path), resolve_(resolve) {}
  bool operator()(const std::string& name, std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* by_name, std::string* warn,
                  std::string* err) override {
    absl::StatusOr<std::string> where = resolve_(name);
    if (!where.ok()) {
      status_ = absl::Status(where.status().code(), absl::StrCat(obj_path_, ": mtllib ", name, ": ",
                                                                 where.status().message()));
      return false;
    }
    std::ifstream in(*where, std::ios::binary);
    if (!in) {
      status_ = absl::NotFoundError(
          absl::StrCat(obj_path_, ": mtllib ", name, ": material file not found: ", *where));
      return false;
    }
    tinyobj::LoadMtl(by_name, materials, &in, warn, err);
    return true;
  }
  const absl::Status& status() const { return status_; }

 private:
  const std::string& obj_path_;
  const SideFileResolver& resolve_;
  absl::Status status_;
};

// `mtl`: also read the MTL files (through `resolve`) and each triangle's
// material; null: .mtl files are not read.
absl::StatusOr<MeshData> LoadObj(const std::string& path, ObjMaterials* mtl,
                                 const SideFileResolver* resolve) {
  std::ifstream probe(path);
  if (!probe) return absl::NotFoundError(absl::StrCat(path, ": cannot open mesh file"));
  if (auto st = CheckObjStatements(path); !st.ok()) return st;
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::string warn, err;
  std::ifstream in(path, std::ios::binary);
  std::optional<ResolvedMtlReader> mtl_reader;
  if (mtl != nullptr) mtl_reader.emplace(path, *resolve);
  // No reader: `mtllib` statements are skipped. Faces are fanned here, in file order.
  tinyobj::MaterialReader* reader =
      mtl_reader ? static_cast<tinyobj::MaterialReader*>(&*mtl_reader) : nullptr;
  const bool parsed = tinyobj::LoadObj(&attrib, &shapes, &materials, &warn, &err, &in, reader,
                                       /*triangulate=*/false, /*default_vcols_fallback=*/false);
  if (mtl_reader && !mtl_reader->status().ok()) return mtl_reader->status();
  if (!parsed) return absl::InvalidArgumentError(absl::StrCat(path, ": malformed OBJ: ", err));
  if (mtl != nullptr) {
    mtl->materials.clear();
    for (const tinyobj::material_t& m : materials) {
      MtlMaterial out;
      out.name = m.name;
      out.kd = Vec3(m.diffuse[0], m.diffuse[1], m.diffuse[2]);
      out.ks = Vec3(m.specular[0], m.specular[1], m.specular[2]);
      out.ke = Vec3(m.emission[0], m.emission[1], m.emission[2]);
      out.tf = Vec3(m.transmittance[0], m.transmittance[1], m.transmittance[2]);
      out.ns = m.shininess;
      out.ni = m.ior;
      out.d = m.dissolve;
      out.illum = m.illum;
      out.map_kd = absl::StrReplaceAll(m.diffuse_texname, {{"\\", "/"}});
      out.map_ke = absl::StrReplaceAll(m.emissive_texname, {{"\\", "/"}});
      mtl->materials.push_back(std::move(out));
    }
    mtl->triangle_material.clear();
    mtl->triangle_uv.clear();
  }
  const bool maps = mtl != nullptr && std::any_of(mtl->materials.begin(), mtl->materials.end(),
                                                  [](const MtlMaterial& m) {
                                                    return !m.map_kd.empty() || !m.map_ke.empty();
                                                  });
  const size_t nt = attrib.texcoords.size() / 2;
  std::vector<TexCoord> corner_uv;
  MeshData out;
  const size_t nv = attrib.vertices.size() / 3;
  const size_t nn = attrib.normals.size() / 3;
  for (size_t i = 0; i < nv; ++i) {
    const Vec3 p(attrib.vertices[3 * i], attrib.vertices[3 * i + 1], attrib.vertices[3 * i + 2]);
    if (!IsFinite(p))
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": vertex ", i + 1, ": non-finite coordinate"));
    out.positions.push_back(p);
  }
  for (size_t i = 0; i < nn; ++i)
    out.normals.emplace_back(attrib.normals[3 * i], attrib.normals[3 * i + 1],
                             attrib.normals[3 * i + 2]);
  std::vector<uint32_t> v;
  std::vector<int32_t> n;
  size_t face_number = 0;
  for (const tinyobj::shape_t& shape : shapes) {
    size_t offset = 0;
    out.triangles.reserve(out.triangles.size() + shape.mesh.num_face_vertices.size());
    for (size_t f = 0; f < shape.mesh.num_face_vertices.size(); ++f) {
      const unsigned char count = shape.mesh.num_face_vertices[f];
      ++face_number;
      v.clear();
      n.clear();
      corner_uv.clear();
      for (size_t k = 0; k < count; ++k) {
        const tinyobj::index_t& idx = shape.mesh.indices[offset + k];
        if (idx.vertex_index < 0 || static_cast<size_t>(idx.vertex_index) >= nv)
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": face ", face_number, ": vertex index out of range"));
        v.push_back(static_cast<uint32_t>(idx.vertex_index));
        if (maps) {
          const int t = idx.texcoord_index;
          TexCoord c{std::nanf(""), std::nanf("")};
          if (t >= 0 && static_cast<size_t>(t) < nt) {
            c = {attrib.texcoords[2 * t], 1.0f - attrib.texcoords[2 * t + 1]};
            if (!std::isfinite(c[0]) || !std::isfinite(c[1]))
              return absl::InvalidArgumentError(
                  absl::StrCat(path, ": face ", face_number, ": non-finite texture coordinate"));
          }
          corner_uv.push_back(c);
        }
        if (idx.normal_index >= 0 && static_cast<size_t>(idx.normal_index) < nn &&
            IsFinite(out.normals[idx.normal_index]))
          n.push_back(idx.normal_index);
      }
      offset += count;
      const size_t before = out.triangles.size();
      if (auto st = AddFan(path, face_number, v, n, out.triangles); !st.ok()) return st;
      if (maps)  // AddFan's order: (0, k, k + 1)
        for (size_t k = 1; k + 1 < corner_uv.size(); ++k)
          mtl->triangle_uv.push_back({corner_uv[0], corner_uv[k], corner_uv[k + 1]});
      if (mtl != nullptr) {
        const int id = f < shape.mesh.material_ids.size() ? shape.mesh.material_ids[f] : -1;
        mtl->triangle_material.insert(
            mtl->triangle_material.end(), out.triangles.size() - before,
            id >= 0 && static_cast<size_t>(id) < materials.size() ? id : -1);
      }
    }
  }
  return out;
}

// An OBJ file read whole.
absl::StatusOr<MeshData> LoadMeshWhole(const std::string& path) {
  std::string lower = absl::AsciiStrToLower(path);
  if (absl::EndsWith(lower, ".obj")) return LoadObj(path, nullptr, nullptr);
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": unsupported mesh format (expected .ply or .obj)"));
}

}  // namespace

MeshVertices::MeshVertices(const MeshData& whole) {
  Reset(false, whole.positions.size(), whole.normals.size());
  for (const Vec3& p : whole.positions) AddPosition(p);
  for (const Vec3& n : whole.normals) AddNormal(n);
}

void MeshVertices::Reset(bool single, size_t positions, size_t normals) {
  single_ = single;
  pf_.clear(), nf_.clear(), pd_.clear(), nd_.clear();
  if (single) {
    pf_.reserve(3 * positions);
    nf_.reserve(3 * normals);
  } else {
    pd_.reserve(3 * positions);
    nd_.reserve(3 * normals);
  }
}

absl::Status ReadMesh(const std::string& path, const MeshBlockFn& block) {
  if (absl::EndsWith(absl::AsciiStrToLower(path), ".ply")) {
    auto header = ReadPlyHeader(path);
    if (!header.ok()) return header.status();
    // Every PLY body is read here, at the speed of the disk.
    return StreamPly(path, *header, block);
  }
  auto whole = LoadMeshWhole(path);
  if (!whole.ok()) return whole.status();
  return block(MeshVertices(*whole), whole->triangles);
}

absl::StatusOr<MeshData> LoadMesh(const std::string& path) {
  MeshData out;
  bool first = true;
  auto st = ReadMesh(path, [&](const MeshVertices& verts, absl::Span<const MeshTriangle> tris) {
    if (first) {
      for (size_t i = 0; i < verts.positions(); ++i) out.positions.push_back(verts.position(i));
      for (size_t i = 0; i < verts.normals(); ++i) out.normals.push_back(verts.normal(i));
      first = false;
    }
    out.triangles.insert(out.triangles.end(), tris.begin(), tris.end());
    return absl::OkStatus();
  });
  if (!st.ok()) return st;
  return out;
}

absl::StatusOr<MeshData> LoadObjWithMaterials(const std::string& path,
                                              const SideFileResolver& resolve, ObjMaterials& out) {
  return LoadObj(path, &out, &resolve);
}

absl::StatusOr<std::vector<std::string>> MtlMapFiles(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open material file"));
  std::vector<std::string> names;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> tok =
        absl::StrSplit(absl::StripAsciiWhitespace(line), absl::ByAnyChar(" \t"), absl::SkipEmpty());
    // Options (-clamp on, -s 1 1 1) come before the file name, which is last.
    if (tok.size() < 2 || (tok[0] != "map_Kd" && tok[0] != "map_Ke")) continue;
    std::string name = absl::StrReplaceAll(tok.back(), {{"\\", "/"}});
    if (std::find(names.begin(), names.end(), name) == names.end()) names.push_back(name);
  }
  return names;
}

absl::StatusOr<std::vector<std::string>> ObjMaterialFiles(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open mesh file"));
  std::vector<std::string> names;
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> tok =
        absl::StrSplit(absl::StripAsciiWhitespace(line), absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (tok.size() < 2 || tok[0] != "mtllib") continue;
    for (size_t k = 1; k < tok.size(); ++k)
      if (std::find(names.begin(), names.end(), tok[k]) == names.end()) names.push_back(tok[k]);
  }
  return names;
}

}  // namespace treeray
