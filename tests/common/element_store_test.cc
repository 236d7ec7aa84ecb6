#include "common/element_store.h"

#include <gtest/gtest.h>

#include <cstring>
#include <random>

namespace treeray {
namespace {

bool SameElement(const Element& a, const Element& b) {
  return a.kind == b.kind && a.smooth == b.smooth && a.flip_normal == b.flip_normal &&
         a.material == b.material && a.object == b.object &&
         std::memcmp(&a.v, &b.v, sizeof a.v) == 0 && a.radius == b.radius &&
         (!a.smooth || std::memcmp(&a.n, &b.n, sizeof a.n) == 0);
}

// Random elements of every kind, flat and smooth triangles mixed (smooth
// first, last and in runs), meshes sharing corners.
std::vector<Element> RandomElements(uint32_t seed, int count) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-10, 10);
  std::vector<Vec3> corners(count / 2 + 3);
  for (Vec3& c : corners) c = Vec3(u(rng), u(rng), u(rng));
  std::vector<Element> out;
  for (int i = 0; i < count; ++i) {
    Element e;
    e.material = rng() % 4;
    e.object = rng() % 9;
    switch (rng() % 5) {
      case 0:
        e.kind = ElementKind::kSphere;
        e.v[0] = Vec3(u(rng), u(rng), u(rng));
        e.radius = 0.1 + std::abs(u(rng));
        break;
      case 1:
        e.kind = ElementKind::kBox;
        e.v[0] = Vec3(u(rng), u(rng), u(rng));
        e.v[1] = e.v[0] + Vec3(1, 2, 3);
        break;
      default:
        e.kind = ElementKind::kTriangle;
        for (Vec3& p : e.v) p = corners[rng() % corners.size()];  // shared corners
        e.flip_normal = rng() % 2;
        e.smooth = (i == 0 || i == count - 1 || rng() % 3 == 0);
        if (e.smooth)
          for (Vec3& n : e.n) n = glm::normalize(Vec3(u(rng), u(rng), u(rng)) + Vec3(0.01));
        break;
    }
    out.push_back(e);
  }
  return out;
}

// Every element comes back exactly as it went in, in any order, with or
// without shared vertices; shared vertices are stored once.
TEST(ElementStore, ElementsComeBackExactlyInAnyOrder) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const std::vector<Element> els = RandomElements(seed, 400);
    std::vector<ElementId> order(els.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<ElementId>(i);
    std::shuffle(order.begin(), order.end(), std::mt19937(seed));
    ElementStore plain, shared;
    VertexSharingBuilder b(shared);
    for (ElementId id : order) {
      plain.Add(id, els[id]);
      b.Add(id, els[id]);
    }
    ASSERT_EQ(plain.size(), els.size());
    ASSERT_EQ(shared.size(), els.size());
    for (size_t k = 0; k < els.size(); ++k) {
      ASSERT_EQ(plain.id(k), order[k]);
      EXPECT_TRUE(SameElement(plain.Get(k), els[order[k]])) << "seed " << seed << " entry " << k;
      EXPECT_TRUE(SameElement(shared.Get(k), els[order[k]])) << "seed " << seed << " entry " << k;
      const Box want = els[order[k]].Bounds(), got = shared.Bounds(k);
      EXPECT_EQ(want.lo, got.lo);
      EXPECT_EQ(want.hi, got.hi);
    }
    EXPECT_LT(shared.vertex_count(), plain.vertex_count() / 2);
    EXPECT_LT(shared.HeapBytes(), plain.HeapBytes());
  }
}

// A triangle is a few indices into shared buffers, not a record of its own.
TEST(ElementStore, AMeshTriangleCostsItsIndicesAndItsShareOfVertices) {
  ElementStore st;
  const int n = 200;  // an n x n grid: 2 n^2 triangles over (n + 1)^2 vertices
  for (int y = 0; y <= n; ++y)
    for (int x = 0; x <= n; ++x) st.AddVertex(Vec3(x, y, 0));
  ElementId id = 0;
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      const uint32_t a = y * (n + 1) + x, b = a + 1, c = a + n + 1, d = c + 1;
      st.AddTriangle(id++, 0, 0, false, {a, b, d});
      st.AddTriangle(id++, 0, 0, false, {a, d, c});
    }
  st.ShrinkToFit();
  const double per = static_cast<double>(st.HeapBytes()) / st.size();
  EXPECT_LT(per, 48.0);  // 20 entry + 12 indices + ~12 for half a vertex
  std::printf("%.1f bytes per triangle\n", per);
}

}  // namespace
}  // namespace treeray
