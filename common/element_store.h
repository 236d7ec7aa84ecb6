// The elements of a scene, or of one slot, stored compactly: triangles as
// three indices into shared double vertex (and normal) buffers, spheres
// and boxes as their few numbers, and per element only its scene id,
// material, object and kind. No per-element objects: an Element (the
// value every test and shading step reads) is made from it on demand.
#pragma once

#include <array>
#include <cstdint>
#include <iterator>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "common/element.h"
#include "common/huge_pages.h"

namespace treeray {

class ElementStore {
 public:
  static constexpr uint32_t kNoNormal = 0xFFFFFFFFu;

  size_t size() const { return entries_.size(); }
  bool empty() const { return entries_.empty(); }
  ElementKind kind(size_t i) const { return entries_[i].kind; }
  // The element's scene id (for a whole scene's store, its index).
  ElementId id(size_t i) const { return entries_[i].id; }
  MaterialId material(size_t i) const { return entries_[i].material; }
  Element Get(size_t i) const;
  Element operator[](size_t i) const { return Get(i); }
  Element back() const { return Get(size() - 1); }
  Box Bounds(size_t i) const;
  // A triangle's double vertices: what the exact test reads per candidate.
  std::array<Vec3, 3> TriangleVerts(size_t i) const {
    const std::array<uint32_t, 3>& f = faces_[entries_[i].index];
    return {verts_[f[0]], verts_[f[1]], verts_[f[2]]};
  }
  // Cache hints for exact tests to come: the entry, then (once it is in)
  // what an analytic element's test reads.
  void PrefetchEntry(size_t i) const { __builtin_prefetch(&entries_[i]); }
  void PrefetchAnalytic(size_t i) const {
    const Entry& e = entries_[i];
    if (e.kind == ElementKind::kSphere) __builtin_prefetch(&spheres_[e.index]);
    if (e.kind == ElementKind::kBox) __builtin_prefetch(&boxes_[e.index]);
  }
  const Vec3& sphere_center(size_t i) const { return spheres_[entries_[i].index].center; }
  double sphere_radius(size_t i) const { return spheres_[entries_[i].index].radius; }

  // Building. A vertex (and a normal) is added once and shared by the
  // triangles that name it; Add(id, element) adds a triangle's own three.
  uint32_t AddVertex(const Vec3& p) {
    verts_.push_back(p);
    return static_cast<uint32_t>(verts_.size() - 1);
  }
  uint32_t AddNormal(const Vec3& n) {
    normals_.push_back(n);
    return static_cast<uint32_t>(normals_.size() - 1);
  }
  // `normals` kNoNormal (each) for a flat triangle; else unit normals.
  // `uv`: the corners' texture coordinates, for a textured triangle.
  void AddTriangle(ElementId id, MaterialId material, uint32_t object, bool flip,
                   std::array<uint32_t, 3> verts,
                   std::array<uint32_t, 3> normals = {kNoNormal, kNoNormal, kNoNormal},
                   const std::array<TexCoord, 3>* uv = nullptr);
  void Add(ElementId id, const Element& e);
  // Frees what building reserved beyond the elements.
  void ShrinkToFit();
  // This store without the entries `drop` marks (one flag per entry), the
  // others in order: their geometry is shared by index, so what the
  // dropped ones used stays unused (an edit's cost follows the change,
  // not the slot's size). `ids`, when not empty, gives every entry's id.
  ElementStore Without(const std::vector<char>& drop, const std::vector<ElementId>& ids = {}) const;
  // The same in place, with no copy of the geometry (placement's last few
  // elements handed on to a child).
  void DropEntries(const std::vector<char>& drop);
  // What the store holds on the heap, in bytes.
  size_t HeapBytes() const;

  size_t vertex_count() const { return verts_.size(); }
  const Vec3& vertex(uint32_t k) const { return verts_[k]; }
  // Every position moved by -origin (Recenter), vertices once each.
  void Translate(const Vec3& offset);

  // Elements in order, by value (for range-for).
  class Iterator {
   public:
    using iterator_category = std::input_iterator_tag;
    using value_type = Element;
    using difference_type = std::ptrdiff_t;
    using pointer = void;
    using reference = Element;
    Iterator(const ElementStore* s, size_t i) : s_(s), i_(i) {}
    Element operator*() const { return s_->Get(i_); }
    Iterator& operator++() {
      ++i_;
      return *this;
    }
    bool operator!=(const Iterator& o) const { return i_ != o.i_; }
    bool operator==(const Iterator& o) const { return i_ == o.i_; }

   private:
    const ElementStore* s_;
    size_t i_;
  };
  Iterator begin() const { return Iterator(this, 0); }
  Iterator end() const { return Iterator(this, size()); }

 private:
  struct Entry {
    ElementId id;
    MaterialId material;
    uint32_t object;
    uint32_t index;  // into faces_, spheres_ or boxes_ by kind
    ElementKind kind;
    bool flip;        // triangle: the mesh's transform mirrors it
    bool uv = false;  // triangle: face_uvs_[index] holds its texture coordinates
  };
  struct Sphere {
    Vec3 center;
    double radius;
  };
  // The arrays a large scene's memory is (common/huge_pages.h).
  template <typename T>
  using Array = std::vector<T, HugePageAllocator<T>>;
  Array<Entry> entries_;
  Array<std::array<uint32_t, 3>> faces_;
  // Per face, its corners' normals; empty while no triangle is smooth.
  Array<std::array<uint32_t, 3>> face_normals_;
  // Per face, its corners' texture coordinates; empty while no triangle
  // is textured (untextured scenes pay nothing for them).
  Array<std::array<TexCoord, 3>> face_uvs_;
  Array<Vec3> verts_;
  Array<Vec3> normals_;
  Array<Sphere> spheres_;
  Array<Box> boxes_;
};

// Adds elements to a store sharing vertices that are bit for bit equal,
// as the triangles of one mesh do (a slot that receives its triangles one
// by one rebuilds its mesh's sharing). The map lives only while building.
class VertexSharingBuilder {
 public:
  explicit VertexSharingBuilder(ElementStore& store) : store_(store) {}
  void Add(ElementId id, const Element& e);

 private:
  using Bits = std::array<uint64_t, 3>;  // a point's coordinates, bit for bit
  // Three words mixed into one (a vertex is looked up per corner of
  // every triangle that arrives: the general byte hash was the cost).
  struct BitsHash {
    size_t operator()(const Bits& b) const {
      uint64_t h = b[0] * 0x9E3779B97F4A7C15ull;
      h = (h ^ (h >> 29) ^ b[1]) * 0xBF58476D1CE4E5B9ull;
      h = (h ^ (h >> 32) ^ b[2]) * 0x94D049BB133111EBull;
      return static_cast<size_t>(h ^ (h >> 31));
    }
  };
  struct BitsEq {
    bool operator()(const Bits& a, const Bits& b) const {
      return a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
    }
  };
  using Map = absl::flat_hash_map<Bits, uint32_t, BitsHash, BitsEq>;
  uint32_t Vertex(const Vec3& p, Map& map, bool normal);
  ElementStore& store_;
  Map verts_;
  Map normals_;
};

}  // namespace treeray
