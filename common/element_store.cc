#include "common/element_store.h"

#include <cstring>

namespace treeray {

void ElementStore::AddTriangle(ElementId id, MaterialId material, uint32_t object, bool flip,
                               std::array<uint32_t, 3> verts, std::array<uint32_t, 3> normals,
                               const std::array<TexCoord, 3>* uv) {
  entries_.push_back({id, material, object, static_cast<uint32_t>(faces_.size()),
                      ElementKind::kTriangle, flip, uv != nullptr});
  if (uv != nullptr && face_uvs_.empty()) face_uvs_.resize(faces_.size());
  if (uv != nullptr || !face_uvs_.empty())
    face_uvs_.push_back(uv != nullptr ? *uv : std::array<TexCoord, 3>{});
  faces_.push_back(verts);
  const bool smooth = normals[0] != kNoNormal;
  if (smooth && face_normals_.empty())
    face_normals_.assign(faces_.size() - 1, {kNoNormal, kNoNormal, kNoNormal});
  if (smooth || !face_normals_.empty()) face_normals_.push_back(normals);
}

void ElementStore::Add(ElementId id, const Element& e) {
  switch (e.kind) {
    case ElementKind::kTriangle: {
      std::array<uint32_t, 3> v{}, n{kNoNormal, kNoNormal, kNoNormal};
      for (int k = 0; k < 3; ++k) v[k] = AddVertex(e.v[k]);
      if (e.smooth)
        for (int k = 0; k < 3; ++k) n[k] = AddNormal(e.n[k]);
      AddTriangle(id, e.material, e.object, e.flip_normal, v, n, e.has_uv ? &e.uv : nullptr);
      return;
    }
    case ElementKind::kSphere:
      entries_.push_back(
          {id, e.material, e.object, static_cast<uint32_t>(spheres_.size()), e.kind, false});
      spheres_.push_back({e.v[0], e.radius});
      return;
    case ElementKind::kBox:
      entries_.push_back(
          {id, e.material, e.object, static_cast<uint32_t>(boxes_.size()), e.kind, false});
      boxes_.push_back(Box{e.v[0], e.v[1]});
      return;
  }
}

ElementStore ElementStore::Without(const std::vector<char>& drop,
                                   const std::vector<ElementId>& ids) const {
  ElementStore out;
  out.entries_.reserve(entries_.size());
  for (size_t i = 0; i < entries_.size(); ++i) {
    if (i < drop.size() && drop[i]) continue;
    out.entries_.push_back(entries_[i]);
    if (!ids.empty()) out.entries_.back().id = ids[i];
  }
  out.faces_ = faces_;
  out.face_normals_ = face_normals_;
  out.face_uvs_ = face_uvs_;
  out.verts_ = verts_;
  out.normals_ = normals_;
  out.spheres_ = spheres_;
  out.boxes_ = boxes_;
  return out;
}

void ElementStore::DropEntries(const std::vector<char>& drop) {
  size_t kept = 0;
  for (size_t i = 0; i < entries_.size(); ++i)
    if (i >= drop.size() || !drop[i]) entries_[kept++] = entries_[i];
  entries_.resize(kept);
}

Element ElementStore::Get(size_t i) const {
  const Entry& en = entries_[i];
  Element e;
  e.kind = en.kind;
  e.material = en.material;
  e.object = en.object;
  switch (en.kind) {
    case ElementKind::kTriangle: {
      e.v = TriangleVerts(i);
      e.flip_normal = en.flip;
      if (!face_normals_.empty() && face_normals_[en.index][0] != kNoNormal) {
        e.smooth = true;
        for (int k = 0; k < 3; ++k) e.n[k] = normals_[face_normals_[en.index][k]];
      }
      if (en.uv) {
        e.has_uv = true;
        e.uv = face_uvs_[en.index];
      }
      break;
    }
    case ElementKind::kSphere:
      e.v[0] = spheres_[en.index].center;
      e.radius = spheres_[en.index].radius;
      break;
    case ElementKind::kBox:
      e.v[0] = boxes_[en.index].lo;
      e.v[1] = boxes_[en.index].hi;
      break;
  }
  return e;
}

Box ElementStore::Bounds(size_t i) const {
  const Entry& en = entries_[i];
  switch (en.kind) {
    case ElementKind::kTriangle: {
      Box b;
      for (uint32_t k : faces_[en.index]) b.Extend(verts_[k]);
      return b;
    }
    case ElementKind::kSphere: {
      const Sphere& s = spheres_[en.index];
      return Box{s.center - Vec3(s.radius), s.center + Vec3(s.radius)};
    }
    case ElementKind::kBox:
      return boxes_[en.index];
  }
  return Box();
}

void ElementStore::ShrinkToFit() {
  entries_.shrink_to_fit();
  faces_.shrink_to_fit();
  face_normals_.shrink_to_fit();
  face_uvs_.shrink_to_fit();
  verts_.shrink_to_fit();
  normals_.shrink_to_fit();
  spheres_.shrink_to_fit();
  boxes_.shrink_to_fit();
}

size_t ElementStore::HeapBytes() const {
  return entries_.capacity() * sizeof(Entry) + faces_.capacity() * sizeof(faces_[0]) +
         face_normals_.capacity() * sizeof(face_normals_[0]) +
         face_uvs_.capacity() * sizeof(face_uvs_[0]) + verts_.capacity() * sizeof(Vec3) +
         normals_.capacity() * sizeof(Vec3) + spheres_.capacity() * sizeof(Sphere) +
         boxes_.capacity() * sizeof(Box);
}

void Element::Translate(const Vec3& offset) {
  switch (kind) {
    case ElementKind::kTriangle:
      for (Vec3& p : v) p += offset;
      break;
    case ElementKind::kSphere:
      v[0] += offset;
      break;
    case ElementKind::kBox:
      v[0] += offset;
      v[1] += offset;
      break;
  }
}

void ElementStore::Translate(const Vec3& offset) {
  for (Vec3& p : verts_) p += offset;
  for (Sphere& s : spheres_) s.center += offset;
  for (Box& b : boxes_) {
    b.lo += offset;
    b.hi += offset;
  }
}

uint32_t VertexSharingBuilder::Vertex(const Vec3& p, Map& map, bool normal) {
  Bits key;
  for (int a = 0; a < 3; ++a) std::memcpy(&key[a], &p[a], sizeof(double));
  auto [it, fresh] = map.try_emplace(key, 0);
  if (fresh) it->second = normal ? store_.AddNormal(p) : store_.AddVertex(p);
  return it->second;
}

void VertexSharingBuilder::Add(ElementId id, const Element& e) {
  if (e.kind != ElementKind::kTriangle) {
    store_.Add(id, e);
    return;
  }
  std::array<uint32_t, 3> v{},
      n{ElementStore::kNoNormal, ElementStore::kNoNormal, ElementStore::kNoNormal};
  for (int k = 0; k < 3; ++k) v[k] = Vertex(e.v[k], verts_, false);
  if (e.smooth)
    for (int k = 0; k < 3; ++k) n[k] = Vertex(e.n[k], normals_, true);
  store_.AddTriangle(id, e.material, e.object, e.flip_normal, v, n, e.has_uv ? &e.uv : nullptr);
}

}  // namespace treeray
