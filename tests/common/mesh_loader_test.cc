#include "common/mesh_loader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

using ::treeray::testing::ScratchDir;

Vec3 P(const MeshData& m, int tri, int corner) { return m.positions[m.triangles[tri].v[corner]]; }
Vec3 N(const MeshData& m, int tri, int corner) { return m.normals[m.triangles[tri].n[corner]]; }

std::string PlyHeader(const std::string& format, const std::string& coord_type, int nv, int nf,
                      const std::string& list = "vertex_indices", bool normals = false,
                      const std::string& index_type = "int") {
  std::string h =
      absl::StrCat("ply\nformat ", format, " 1.0\ncomment test\nelement vertex ", nv, "\n");
  for (const char* c : {"x", "y", "z"}) absl::StrAppend(&h, "property ", coord_type, " ", c, "\n");
  if (normals)
    for (const char* c : {"nx", "ny", "nz"}) absl::StrAppend(&h, "property float ", c, "\n");
  absl::StrAppend(&h, "property uchar red\n");  // ignored
  absl::StrAppend(&h, "element face ", nf, "\nproperty list uchar ", index_type, " ", list, "\n");
  absl::StrAppend(&h, "end_header\n");
  return h;
}

template <typename T>
void Put(std::string& out, T v, bool big_endian) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian) std::reverse(b, b + sizeof(T));
  out.append(b, sizeof(T));
}

// A unit quad (4 vertices, 1 quad face) and one triangle, as binary PLY.
std::string BinaryPly(bool big_endian, bool doubles) {
  std::string s = PlyHeader(big_endian ? "binary_big_endian" : "binary_little_endian",
                            doubles ? "double" : "float", 4, 2, "vertex_index");
  const double v[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  for (auto& p : v) {
    for (double c : p) {
      if (doubles)
        Put<double>(s, c, big_endian);
      else
        Put<float>(s, static_cast<float>(c), big_endian);
    }
    Put<uint8_t>(s, 255, big_endian);
  }
  Put<uint8_t>(s, 4, big_endian);
  for (int32_t i : {0, 1, 2, 3}) Put<int32_t>(s, i, big_endian);
  Put<uint8_t>(s, 3, big_endian);
  for (int32_t i : {0, 2, 3}) Put<int32_t>(s, i, big_endian);
  return s;
}

TEST(MeshLoader, AsciiPlyWithNormalsFansQuads) {
  ScratchDir dir;
  std::string s = PlyHeader("ascii", "float", 4, 1, "vertex_indices", true);
  absl::StrAppend(&s, "0 0 0 0 0 1 1\n1 0 0 0 0 1 1\n1 1 0 0 0 1 1\n0 1 0 0 0 1 1\n4 0 1 2 3\n");
  auto m = LoadMesh(dir.Write("q.ply", s));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->triangles.size(), 2u);
  EXPECT_EQ(P(*m, 0, 2), Vec3(1, 1, 0));
  EXPECT_EQ(P(*m, 1, 0), Vec3(0, 0, 0));  // fanned from the first vertex
  EXPECT_EQ(P(*m, 1, 2), Vec3(0, 1, 0));
  EXPECT_TRUE(m->triangles[0].has_normals());
  EXPECT_EQ(N(*m, 0, 0), Vec3(0, 0, 1));
}

TEST(MeshLoader, BinaryPlyBothEndiansFloatAndDouble) {
  for (bool be : {false, true}) {
    for (bool dbl : {false, true}) {
      ScratchDir dir;
      auto m = LoadMesh(dir.Write("b.PLY", BinaryPly(be, dbl)));
      ASSERT_TRUE(m.ok()) << m.status() << " be=" << be << " double=" << dbl;
      ASSERT_EQ(m->triangles.size(), 3u);
      EXPECT_EQ(P(*m, 0, 1), Vec3(1, 0, 0));
      EXPECT_EQ(P(*m, 2, 1), Vec3(1, 1, 0));  // the second face, in file order
      EXPECT_FALSE(m->triangles[0].has_normals());
    }
  }
}

TEST(MeshLoader, PlyFaceWithTwoVerticesIsAnError) {
  ScratchDir dir;
  std::string s = PlyHeader("ascii", "float", 3, 2);
  absl::StrAppend(&s, "0 0 0 1\n1 0 0 1\n0 1 0 1\n3 0 1 2\n2 0 1\n");
  auto m = LoadMesh(dir.Write("bad.ply", s));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("bad.ply"), std::string::npos) << m.status();
  EXPECT_NE(m.status().message().find("face 2"), std::string::npos) << m.status();
}

TEST(MeshLoader, PlyIndexOutOfRangeIsAnError) {
  ScratchDir dir;
  std::string s = PlyHeader("ascii", "float", 3, 1);
  absl::StrAppend(&s, "0 0 0 1\n1 0 0 1\n0 1 0 1\n3 0 1 7\n");
  auto m = LoadMesh(dir.Write("oor.ply", s));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("oor.ply"), std::string::npos) << m.status();
}

TEST(MeshLoader, TruncatedBinaryPlyIsAnError) {
  ScratchDir dir;
  std::string s = BinaryPly(false, false);
  s.resize(s.size() - 7);
  auto m = LoadMesh(dir.Write("cut.ply", s));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("cut.ply"), std::string::npos) << m.status();
}

TEST(MeshLoader, TruncatedAsciiPlyIsAnError) {
  ScratchDir dir;
  std::string s = PlyHeader("ascii", "float", 3, 3);
  absl::StrAppend(&s, "0 0 0 1\n1 0 0 1\n0 1 0 1\n3 0 1 2\n");
  auto m = LoadMesh(dir.Write("short.ply", s));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("short.ply"), std::string::npos) << m.status();
}

TEST(MeshLoader, ObjFaceFormsAndNegativeIndices) {
  ScratchDir dir;
  const std::string obj =
      "# test\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\nvt 0 0\r\nvn 0 0 1\r\n"
      "o a\r\nusemtl red\r\nf 1 2 3\r\nf 1/1 3/1 4/1\r\nusemtl blue\r\n"
      "f 1//1 2//1 3//1\r\nf 1/1/1 2/1/1 3/1/1 4/1/1\r\ng b\r\nf -4 -3 -2\r\n";
  auto m = LoadMesh(dir.Write("m.obj", obj));
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->triangles.size(), 6u);
  EXPECT_FALSE(m->triangles[0].has_normals());
  EXPECT_FALSE(m->triangles[1].has_normals());
  EXPECT_EQ(P(*m, 1, 2), Vec3(0, 1, 0));
  EXPECT_TRUE(m->triangles[2].has_normals());
  EXPECT_TRUE(m->triangles[3].has_normals());
  EXPECT_EQ(P(*m, 4, 1), Vec3(1, 1, 0));  // second fan triangle of the quad
  EXPECT_EQ(P(*m, 4, 2), Vec3(0, 1, 0));
  EXPECT_EQ(P(*m, 5, 0), Vec3(0, 0, 0));  // -4 of 4 vertices = vertex 1
  EXPECT_EQ(P(*m, 5, 2), Vec3(1, 1, 0));
}

TEST(MeshLoader, ObjIndexOutOfRangeIsAnError) {
  ScratchDir dir;
  auto m = LoadMesh(dir.Write("oor.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("oor.obj"), std::string::npos) << m.status();
}

TEST(MeshLoader, ObjFaceWithTwoVerticesIsAnError) {
  ScratchDir dir;
  auto m = LoadMesh(dir.Write("two.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("face 2"), std::string::npos) << m.status();
}

TEST(MeshLoader, ObjNonFiniteCoordinateIsAnError) {
  ScratchDir dir;
  auto m = LoadMesh(dir.Write("inf.obj", "v 0 0 0\nv 1e999 0 0\nv 0 1 0\nf 1 2 3\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("vertex 2"), std::string::npos) << m.status();
}

TEST(MeshLoader, ObjNormalIndexBeyondTheFilesNormalsIsAnError) {
  ScratchDir dir;
  auto m = LoadMesh(dir.Write(
      "vn.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1//1 2//2 3//1\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("vn.obj"), std::string::npos) << m.status();
  EXPECT_NE(m.status().message().find("face 2"), std::string::npos) << m.status();
  EXPECT_NE(m.status().message().find("normal index 2"), std::string::npos) << m.status();
}

TEST(MeshLoader, ObjNegativeNormalIndexBeforeTheFirstNormalIsAnError) {
  ScratchDir dir;
  auto m =
      LoadMesh(dir.Write("neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//-1 2//-2 3//-1\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("face 1"), std::string::npos) << m.status();
  EXPECT_NE(m.status().message().find("normal index -2"), std::string::npos) << m.status();
}

TEST(MeshLoader, ObjTextureIndexBeyondTheFilesTexcoordsIsAnError) {
  ScratchDir dir;
  auto m = LoadMesh(dir.Write("vt.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/3\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("face 1"), std::string::npos) << m.status();
  EXPECT_NE(m.status().message().find("texture coordinate index 3"), std::string::npos)
      << m.status();
}

TEST(MeshLoader, ObjZeroOrMalformedIndexIsAnError) {
  ScratchDir dir;
  for (const char* face : {"f 0 1 2", "f 1 2 x", "f 1/1/1/1 2 3"}) {
    auto m = LoadMesh(dir.Write("z.obj", absl::StrCat("v 0 0 0\nv 1 0 0\nv 0 1 0\n", face, "\n")));
    ASSERT_FALSE(m.ok()) << face;
    EXPECT_NE(m.status().message().find("face 1"), std::string::npos) << face << ": " << m.status();
  }
}

TEST(MeshLoader, PlyListCountThatDisagreesWithItsLineIsAnError) {
  ScratchDir dir;
  for (const char* faces : {"3 0 1\n3 0 1 2\n", "3 0 1 2 3\n3 0 1 2\n"}) {
    std::string s = PlyHeader("ascii", "float", 4, 2);
    absl::StrAppend(&s, "0 0 0 1\n1 0 0 1\n0 1 0 1\n1 1 0 1\n", faces);
    auto m = LoadMesh(dir.Write("len.ply", s));
    ASSERT_FALSE(m.ok()) << faces;
    EXPECT_NE(m.status().message().find("len.ply"), std::string::npos) << m.status();
    EXPECT_NE(m.status().message().find("face 1"), std::string::npos) << m.status();
  }
}

TEST(MeshLoader, PlyVertexLineWithMissingPropertyIsAnError) {
  ScratchDir dir;
  std::string s = PlyHeader("ascii", "float", 3, 1);
  absl::StrAppend(&s, "0 0 0 1\n1 0 0\n0 1 0 1\n3 0 1 2\n");
  auto m = LoadMesh(dir.Write("vx.ply", s));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("vertex 2"), std::string::npos) << m.status();
}

TEST(MeshLoader, BinaryPlyFacesOfFewerThanThreeAreErrors) {
  for (uint8_t count : {0, 1, 2}) {
    ScratchDir dir;
    std::string s = PlyHeader("binary_little_endian", "float", 3, 2);
    for (float c : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f}) Put<float>(s, c, false);
    for (int i = 0; i < 3; ++i) s.insert(s.size() - 12 * (2 - i), 1, '\xff');  // the red byte
    Put<uint8_t>(s, 3, false);
    for (int32_t i : {0, 1, 2}) Put<int32_t>(s, i, false);
    Put<uint8_t>(s, count, false);
    for (int32_t i = 0; i < count; ++i) Put<int32_t>(s, i, false);
    auto m = LoadMesh(dir.Write("few.ply", s));
    ASSERT_FALSE(m.ok()) << int(count);
    EXPECT_NE(m.status().message().find("face 2"), std::string::npos) << m.status();
  }
}

// Counts a header declares are checked against the file before anything
// is reserved: a tiny file claiming 10^18 vertices, or records without
// properties, is an error, not an allocation.
TEST(MeshLoader, BinaryPlyCountsBeyondTheFileAreErrors) {
  ScratchDir dir;
  for (const std::string& count :
       {std::string("1000000000000000000"), std::string("18446744073709551615")}) {
    std::string s = "ply\nformat binary_little_endian 1.0\nelement vertex " + count +
                    "\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n"
                    "property list uchar int vertex_indices\nend_header\n";
    s.append(64, '\0');
    auto m = LoadMesh(dir.Write("huge.ply", s));
    ASSERT_FALSE(m.ok());
    EXPECT_NE(m.status().message().find("huge.ply"), std::string::npos) << m.status();
  }
  std::string s =
      "ply\nformat binary_little_endian 1.0\nelement junk 1000000000\nelement vertex 3\n"
      "property float x\nproperty float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  s.append(64, '\0');
  auto m = LoadMesh(dir.Write("junk.ply", s));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("junk"), std::string::npos) << m.status();
}

TEST(MeshLoader, UnknownExtensionIsAnError) {
  ScratchDir dir;
  auto m = LoadMesh(dir.Write("x.stl", "solid"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("x.stl"), std::string::npos);
}

TEST(MeshLoader, SharedMeshesLoadWithTheirFaceCounts) {
  auto bunny = LoadMesh(::treeray::testing::ScenePath("meshes/bun_zipper_res4.ply"));
  ASSERT_TRUE(bunny.ok()) << bunny.status();
  EXPECT_EQ(bunny->triangles.size(), 948u);
  auto be = LoadMesh(::treeray::testing::ScenePath("meshes/bun_zipper_res2_be.ply"));
  ASSERT_TRUE(be.ok()) << be.status();
  EXPECT_EQ(be->triangles.size(), 16301u);
}

// The direct binary reader gives exactly what assimp gives on every
// binary PLY the project ships (both endians, with and without normals).
// Whether the first 200 bytes of the PLY at `path` hold `line`.
bool PlyHeaderSays(const std::string& path, const std::string& line) {
  std::ifstream probe(path, std::ios::binary);
  std::string head(200, '\0');
  probe.read(head.data(), 200);
  return head.find(line) != std::string::npos;
}

TEST(MeshLoader, BinaryPlyReadDirectlyEqualsAssimp) {
  int binary = 0;
  for (const char* name :
       {"meshes/bun_zipper_res4.ply", "meshes/bun_zipper_res2_be.ply", "meshes/bun_zipper.ply",
        "meshes/stanford_dragon_100k.ply", "meshes/xyzrgb_dragon_100k.ply"}) {
    const std::string path = ::treeray::testing::ScenePath(name);
    if (!PlyHeaderSays(path, "format binary")) continue;
    ++binary;
    auto direct = LoadMesh(path);
    auto assimp = LoadPlyWithAssimp(path);
    ASSERT_TRUE(direct.ok()) << direct.status();
    ASSERT_TRUE(assimp.ok()) << assimp.status();
    ASSERT_EQ(direct->positions.size(), assimp->positions.size()) << name;
    ASSERT_EQ(direct->triangles.size(), assimp->triangles.size()) << name;
    for (size_t i = 0; i < direct->positions.size(); ++i)
      ASSERT_EQ(direct->positions[i], assimp->positions[i]) << name;
    for (size_t i = 0; i < direct->triangles.size(); ++i) {
      ASSERT_EQ(direct->triangles[i].v, assimp->triangles[i].v) << name << " triangle " << i;
      ASSERT_EQ(direct->triangles[i].n, assimp->triangles[i].n) << name << " triangle " << i;
      for (int k = 0; k < 3 && direct->triangles[i].has_normals(); ++k)
        ASSERT_EQ(N(*direct, i, k), N(*assimp, i, k)) << name;
    }
  }
  EXPECT_GE(binary, 2);
}

// ASCII bodies are read by the same reader (no third-party parser sees an
// upload); on every ASCII PLY the project ships it gives what assimp gives,
// but for coordinates assimp's fast_atof misses by one float step (this
// reader rounds each decimal once, correctly: std::strtof's value).
TEST(MeshLoader, AsciiPlyReadDirectlyEqualsAssimp) {
  int ascii = 0;
  for (const char* name : {"meshes/bun_zipper_res4.ply", "meshes/bun_zipper_res3.ply",
                           "meshes/bun_zipper_res2.ply", "meshes/bun_zipper.ply"}) {
    const std::string path = ::treeray::testing::ScenePath(name);
    if (!PlyHeaderSays(path, "format ascii")) continue;
    ++ascii;
    auto direct = LoadMesh(path);
    auto assimp = LoadPlyWithAssimp(path);
    ASSERT_TRUE(direct.ok()) << direct.status();
    ASSERT_TRUE(assimp.ok()) << assimp.status();
    ASSERT_EQ(direct->positions.size(), assimp->positions.size()) << name;
    ASSERT_EQ(direct->triangles.size(), assimp->triangles.size()) << name;
    size_t off_by_a_step = 0;
    for (size_t i = 0; i < direct->positions.size(); ++i)
      for (int c = 0; c < 3; ++c) {
        const float d = static_cast<float>(direct->positions[i][c]),
                    a = static_cast<float>(assimp->positions[i][c]);
        if (d == a) continue;
        ASSERT_TRUE(std::nextafter(a, d) == d)
            << name << " vertex " << i << ": " << d << " vs " << a;
        ++off_by_a_step;
      }
    for (size_t i = 0; i < direct->triangles.size(); ++i)
      ASSERT_EQ(direct->triangles[i].v, assimp->triangles[i].v) << name;
    std::printf("%s: %zu of %zu coordinates one float step from assimp's\n", name, off_by_a_step,
                3 * direct->positions.size());
  }
  EXPECT_GE(ascii, 1);
}

// Layouts once handed to assimp are read here or refused naming what is
// wrong: a second vertex element is skipped like any other, an unknown
// type or a property declared twice is an error, a token that is no
// number names its record.
TEST(MeshLoader, PlyLayoutsBeyondTheCommonOnes) {
  ScratchDir dir;
  const std::string head =
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\n";
  const std::string faces = "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  auto m = LoadMesh(dir.Write("two.ply", head + "element vertex 1\nproperty float x\n" + faces +
                                             "0 0 0\n1 0 0\n0 1 0\n7\n3 0 1 2\n"));
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->positions.size(), 3u);
  EXPECT_EQ(m->triangles.size(), 1u);
  m = LoadMesh(
      dir.Write("type.ply",
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float128 z\n" +
                    faces));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("'z'"), std::string::npos) << m.status();
  m = LoadMesh(dir.Write("twice.ply", head + "property float x\n" + faces));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("declared twice"), std::string::npos) << m.status();
  m = LoadMesh(dir.Write("nan.ply", head + faces + "0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n"));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("vertex 2: 'zero' is not a number"), std::string::npos)
      << m.status();
  m = LoadMesh(
      dir.Write("order.ply",
                "ply\nformat binary_little_endian 1.0\nelement face 1\n"
                "property list uchar int vertex_indices\nelement vertex 3\nproperty float x\n"
                "property float y\nproperty float z\nend_header\n" +
                    std::string(64, '\0')));
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("faces come before"), std::string::npos) << m.status();
}

// The inputs with which fuzz_mesh_ply broke the heap inside assimp (the
// loader's old fallback): read without it now, they load or fail cleanly.
TEST(MeshLoader, FuzzFindingsLoadOrFailCleanly) {
  const std::string dir = std::string(TREERAY_SOURCE_DIR) + "/tests/fuzz/findings/mesh_ply";
  int inputs = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    ScratchDir scratch;
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    auto m = LoadMesh(scratch.Write("finding.ply", bytes));
    if (m.ok()) {
      for (const MeshTriangle& t : m->triangles)
        for (uint32_t v : t.v) ASSERT_LT(v, m->positions.size());
    }
    ++inputs;
  }
  EXPECT_GE(inputs, 2);
}

// A binary PLY streams its faces in blocks, never all at once, and the
// blocks in order are the whole mesh; a block's error ends the read.
TEST(MeshLoader, BinaryPlyFacesStreamInBlocks) {
  const std::string path = ::treeray::testing::ScenePath("meshes/stanford_dragon_100k.ply");
  auto whole = LoadPlyWithAssimp(path);
  ASSERT_TRUE(whole.ok()) << whole.status();
  ASSERT_GT(whole->triangles.size(), 70000u);
  size_t blocks = 0, next = 0, largest = 0;
  auto st = ReadMesh(path, [&](const MeshVertices& verts, absl::Span<const MeshTriangle> tris) {
    ++blocks;
    largest = std::max(largest, tris.size());
    EXPECT_EQ(verts.positions(), whole->positions.size());
    for (const MeshTriangle& t : tris) {
      EXPECT_EQ(t.v, whole->triangles[next].v);
      for (int k = 0; k < 3; ++k) EXPECT_EQ(verts.position(t.v[k]), whole->positions[t.v[k]]);
      ++next;
    }
    return absl::OkStatus();
  });
  ASSERT_TRUE(st.ok()) << st;
  EXPECT_EQ(next, whole->triangles.size());
  EXPECT_GE(blocks, 2u);
  EXPECT_LT(largest, whole->triangles.size());
  size_t calls = 0;
  st = ReadMesh(path, [&](const MeshVertices&, absl::Span<const MeshTriangle>) {
    ++calls;
    return absl::CancelledError("enough");
  });
  EXPECT_EQ(st.code(), absl::StatusCode::kCancelled);
  EXPECT_EQ(calls, 1u);
}

}  // namespace
}  // namespace treeray
