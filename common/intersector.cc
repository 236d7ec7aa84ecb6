#include "common/intersector.h"

#include <sys/mman.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/huge_pages.h"
#include "common/primitives.h"
#include "common/status_macros.h"
#include "common/tsan_handoff.h"

namespace treeray {

namespace {
constexpr unsigned kTriangleGeom = 0;
constexpr unsigned kAnalyticGeom = 1;

// Embree's float t of a candidate differs from the double t of the same
// element by the float rounding of the ray (2^-24 of |origin| + t) and of
// the cover's vertices (2^-24 of their magnitude M), over the sine of the
// angle between the ray and the surface: a candidate is refused only when
// its float t lies beyond 2^-10 of |origin| + t + M of its double t, which
// holds for rays down to about 0.01 degrees off a surface.
constexpr double kFloatT = 0x1p-10;
// Culling must let through every candidate a nearer t allows, so it needs
// a bound on M over the covers: the largest M here, or, where that is
// large (a huge triangle near the camera), kNear times |origin| + t plus
// the covers' slack: a triangle large for its distance from the frame's
// origin is covered in pieces that shrink towards the origin until each
// piece's M is at most kNear times its distance.
constexpr double kNear = 16;
// kNear and the slack with room for the hit on the cover and the one on
// the triangle being up to the refusal's bound apart.
constexpr double kNearBound = 17;
constexpr double kSlackBound = 1.0625;
// How far before tmin Embree's float ray starts: a candidate whose float
// t rounds below the start is still proposed. Narrower than kFloatT (a
// pull-back by the covers' magnitude would send rays in a node holding a
// huge triangle far behind their start, to meet everything there): a ray
// that grazes a surface within float error of its own start may miss it.
constexpr double kFloatBase = 0x1p-17;
// Covers and bounds are grown by 2^-19 of (|element| + reach): four times
// the float rounding of the ray and the vertices together.
constexpr double kCoverMargin = 0x1p-19;

// The float next to f towards +/- infinity, inline (std::nextafter is a
// library call, and these run for every candidate). f is finite.
float FloatStep(float f, bool up) {
  if (f == 0)
    return up ? std::numeric_limits<float>::denorm_min()
              : -std::numeric_limits<float>::denorm_min();
  uint32_t bits;
  std::memcpy(&bits, &f, sizeof bits);
  bits += ((f > 0) == up) ? 1 : -1;
  std::memcpy(&f, &bits, sizeof bits);
  return f;
}
float RoundDown(double x) {
  const float f = static_cast<float>(x);
  return static_cast<double>(f) > x && std::isfinite(f) ? FloatStep(f, false) : f;
}
float RoundUp(double x) {
  const float f = static_cast<float>(x);
  return static_cast<double>(f) < x && std::isfinite(f) ? FloatStep(f, true) : f;
}

double MaxAbs(const Box& b) { return std::max(MaxAbsComponent(b.lo), MaxAbsComponent(b.hi)); }

// Where Embree's float ray starts, as a parameter of the double ray: a
// little before tmin, so that a candidate whose float t rounds below the
// start is still proposed (Embree's tnear cannot be negative).
double FloatBase(const RaySegment& r) {
  return r.tmin - kFloatBase * (MaxAbsComponent(r.origin) + r.tmin);
}

constexpr size_t kFloatsPerCover = 9;  // a cover triangle's three vertices

// Covers as they are made: 9 floats per cover triangle, in blocks of 4
// MiB mapped on their own. How many covers a triangle gets is known only
// once it is made, and a vector grown past its reserve would hold twice
// the covers for a moment (the 1M mesh's peak, 72 bytes a triangle).
// Heap blocks, once freed, stayed in the process's resident set while the
// BVH was built (malloc's threshold for mapping rises after big frees):
// unmapped, their pages go back.
class CoverFloats {
 public:
  CoverFloats() = default;
  CoverFloats(const CoverFloats&) = delete;
  CoverFloats& operator=(const CoverFloats&) = delete;
  ~CoverFloats() { Release(); }

  // Whether the first block goes on huge pages: only for a set expected
  // to fill kHugeArrayFrom (a small set's block would fault in 2 MiB for
  // kilobytes). Every later block does: covers past one block fill it.
  void set_huge(bool huge) { huge_ = huge; }
  void push_back(float f) {
    if (out_of_memory_) return;
    if (size_ % kBlock == 0) {
      void* p = MapHuge(kBlock * sizeof(float), huge_ || !blocks_.empty());
      if (p == nullptr) {
        out_of_memory_ = true;
        return;
      }
      blocks_.push_back(static_cast<float*>(p));
    }
    blocks_.back()[size_ % kBlock] = f;
    ++size_;
  }
  // A block could not be mapped: what was pushed since is lost.
  bool out_of_memory() const { return out_of_memory_; }
  size_t size() const { return size_; }
  float operator[](size_t i) const { return blocks_[i / kBlock][i % kBlock]; }
  // Copies every float to `out` in order, unmapping each block once copied.
  float* MoveTo(float* out) {
    for (size_t b = 0; b < blocks_.size(); ++b) {
      const size_t n = std::min(kBlock, size_ - b * kBlock);
      out = std::copy(blocks_[b], blocks_[b] + n, out);
      munmap(blocks_[b], kBlock * sizeof(float));
      blocks_[b] = nullptr;
    }
    blocks_.clear();
    size_ = 0;
    return out;
  }

 private:
  static constexpr size_t kBlock = size_t{1} << 20;
  void Release() {
    for (float* b : blocks_)
      if (b != nullptr) munmap(b, kBlock * sizeof(float));
    blocks_.clear();
  }
  std::vector<float*> blocks_;
  size_t size_ = 0;
  bool huge_ = true;
  bool out_of_memory_ = false;
};

// Appends the float cover of triangle `v`, grown in its plane by `m`, to
// `out` as 9 floats per cover triangle; returns how many (0 for a
// triangle without area, which no ray can hit).
int AppendCover(const std::array<Vec3, 3>& v, double m, CoverFloats& out) {
  const Vec3 normal = glm::cross(v[1] - v[0], v[2] - v[0]);
  const double area2 = glm::length(normal);
  if (!(area2 > 0)) return 0;
  double longest = 0;
  int k = 0;
  for (int i = 0; i < 3; ++i) {
    const double len = glm::length(v[(i + 1) % 3] - v[i]);
    if (len > longest) longest = len, k = i;
  }
  auto emit = [&out](const Vec3& a, const Vec3& b, const Vec3& c) {
    for (const Vec3* p : {&a, &b, &c})
      for (int i = 0; i < 3; ++i) out.push_back(static_cast<float>((*p)[i]));
  };
  // The grown triangle: each vertex moved out along its angle's bisector
  // to distance m from both of its edges' lines, m / sin(angle / 2) away.
  Vec3 g[3];
  bool grown = true;
  for (int i = 0; i < 3 && grown; ++i) {
    const Vec3 a = glm::normalize(v[(i + 1) % 3] - v[i]);
    const Vec3 b = glm::normalize(v[(i + 2) % 3] - v[i]);
    const double half_sin = 0.5 * glm::length(a - b);
    const double bis = glm::length(a + b);
    const double shift = m / half_sin;
    if (!(bis > 1e-6) || (shift > 16 * m && shift > 0.01 * longest))
      grown = false;
    else
      g[i] = v[i] - (a + b) * (shift / bis);
  }
  if (grown) {
    emit(g[0], g[1], g[2]);
    return 1;
  }
  // A sliver: the rectangle around it along its longest edge, grown by m,
  // as two triangles.
  const Vec3 e = glm::normalize(v[(k + 1) % 3] - v[k]);
  const Vec3 w = glm::normalize(glm::cross(normal / area2, e));
  double s0 = 0, s1 = 0, r0 = 0, r1 = 0;
  for (const Vec3& p : v) {
    const Vec3 q = p - v[k];
    s0 = std::min(s0, glm::dot(q, e)), s1 = std::max(s1, glm::dot(q, e));
    r0 = std::min(r0, glm::dot(q, w)), r1 = std::max(r1, glm::dot(q, w));
  }
  s0 -= m, s1 += m, r0 -= m, r1 += m;
  const Vec3 c0 = v[k] + s0 * e + r0 * w, c1 = v[k] + s1 * e + r0 * w;
  const Vec3 c2 = v[k] + s1 * e + r1 * w, c3 = v[k] + s0 * e + r1 * w;
  emit(c0, c1, c2);
  emit(c0, c2, c3);
  return 2;
}

// A triangle's cover pieces at the most: a thin triangle through the
// camera would otherwise be cut without end. Past it a piece stays as it
// is and its slack says so (culling is looser there, never wrong).
constexpr int kMaxPieces = 64;

struct Piece {
  std::array<Vec3, 3> v;
  double excess;  // > 0: its magnitude may pass kNear times its distance from the origin
};

Piece MakePiece(const std::array<Vec3, 3>& v) {
  const Vec3 c = (v[0] + v[1] + v[2]) / 3.0;
  const double radius =
      std::max({glm::length(v[0] - c), glm::length(v[1] - c), glm::length(v[2] - c)});
  return {v, glm::length(c) + radius - kNear * (glm::length(c) - radius)};
}

// The largest magnitude of a cover's float vertices.
double CoverMagnitude(const float* f) {
  float m = 0;
  for (int i = 0; i < 9; ++i) m = std::max(m, std::abs(f[i]));
  return m;
}

// What the covers made so far need from the bounds: the largest float
// magnitude and the largest slack.
struct CoverExtent {
  double magnitude = 0;
  double slack = 0;
};

// Appends the cover of one piece; its magnitude and its slack, what that
// magnitude exceeds kNear times its distance from the origin by, widen
// `extent`.
int AppendPieceCover(const std::array<Vec3, 3>& v, double reach, CoverFloats& out,
                     CoverExtent& extent) {
  const double mag =
      std::max({MaxAbsComponent(v[0]), MaxAbsComponent(v[1]), MaxAbsComponent(v[2])});
  const size_t first = out.size();
  const int n = AppendCover(v, kCoverMargin * (mag + reach), out);
  for (int k = 0; k < n; ++k) {
    float f[9];
    for (int i = 0; i < 9; ++i) f[i] = out[first + 9 * static_cast<size_t>(k) + i];
    const Vec3 p[3] = {Vec3(f[0], f[1], f[2]), Vec3(f[3], f[4], f[5]), Vec3(f[6], f[7], f[8])};
    const double m = CoverMagnitude(f);
    const Vec3 pc = (p[0] + p[1] + p[2]) / 3.0;
    const double pr =
        std::max({glm::length(p[0] - pc), glm::length(p[1] - pc), glm::length(p[2] - pc)});
    const double near =
        std::max(0.0, glm::length(pc) - pr);  // no point of the cover is nearer the origin
    extent.magnitude = std::max(extent.magnitude, m);
    extent.slack = std::max(extent.slack, m - kNear * near);
  }
  return n;
}

// Appends the covers of triangle `v`, cut into pieces (the worst first,
// each in two across its longest edge, at most kMaxPieces) until each
// one's magnitude is at most kNear times its distance from the origin (the
// frame's: the camera), so that a piece's float vertices are as precise as
// the rays that meet it need. A function of the triangle alone: the same
// covers on every slot. Returns how many covers.
int AppendPieces(const std::array<Vec3, 3>& v, double reach, CoverFloats& out,
                 CoverExtent& extent) {
  Piece whole = MakePiece(v);
  if (whole.excess <= 0) return AppendPieceCover(v, reach, out, extent);  // nearly every triangle
  auto less = [](const Piece& a, const Piece& b) { return a.excess < b.excess; };
  std::vector<Piece> heap{whole};
  int pieces = 1, n = 0;
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), less);
    const Piece p = heap.back();
    heap.pop_back();
    if (p.excess > 0 && pieces < kMaxPieces) {
      int k = 0;  // the longest edge runs from corner k to k + 1
      for (int i = 1; i < 3; ++i)
        if (glm::length(p.v[(i + 1) % 3] - p.v[i]) > glm::length(p.v[(k + 1) % 3] - p.v[k])) k = i;
      const Vec3 a = p.v[k], b = p.v[(k + 1) % 3], c = p.v[(k + 2) % 3], m = 0.5 * (a + b);
      for (const std::array<Vec3, 3>& half :
           {std::array<Vec3, 3>{a, m, c}, std::array<Vec3, 3>{m, b, c}}) {
        heap.push_back(MakePiece(half));
        std::push_heap(heap.begin(), heap.end(), less);
      }
      ++pieces;
      continue;
    }
    n += AppendPieceCover(p.v, reach, out, extent);
  }
  return n;
}

}  // namespace

// One ray's query: the double ray and its running (t, id) best. A packet
// query has one per lane; Embree's ray id names the lane, since callbacks
// may see a packet reordered or split.
struct ElementIntersector::Lane {
  const ElementIntersector* self;
  const ElementStore* store;  // where entries are read
  const uint32_t* current;    // built entry -> store entry; null: the same
  RaySegment ray;             // tmax: the inclusive limit of this query
  double origin_mag;          // |origin|, componentwise max
  double origin_norm;         // |origin|, Euclidean
  double base;                // Embree's t' = t - base
  double best_t;
  ElementId best;
  uint32_t best_entry;  // best's store entry, once this query found it
  bool found;
  // The largest float t' a candidate with double t may have on a cover of
  // magnitude `m` (a function of the ray and the element alone, so the
  // same on every slot).
  float FloatLimit(double t, double m) const {
    if (std::isinf(t)) return INFINITY;
    return RoundUp(t + kFloatT * (t + origin_mag + m) - base);
  }
  // The culling distance once t is the best: no candidate that a nearer t
  // allows is culled (its cover's magnitude is within both bounds).
  float CullLimit(double t) const {
    if (std::isinf(t)) return INFINITY;
    return FloatLimit(t, std::min(self->max_cover_mag_, kNearBound * (origin_norm + t) +
                                                            kSlackBound * self->cover_slack_));
  }
  double CoverMag(unsigned prim) const {
    return CoverMagnitude(self->cover_verts_ + 9 * static_cast<size_t>(prim));
  }
  void Init(const ElementIntersector* s, const RaySegment& r, EntryView view) {
    self = s;
    store = view.store != nullptr ? view.store : s->elements_;
    current = view.current;
    ray = r;
    origin_mag = MaxAbsComponent(r.origin);
    origin_norm = glm::length(r.origin);
    base = FloatBase(r);
    best_t = kInfinity;
    best = kNoElement;
    best_entry = Hit::kNoEntry;
    found = false;
  }
  // The store entry of built entry `built`; kGone when it was removed.
  uint32_t Current(uint32_t built) const { return current == nullptr ? built : current[built]; }
  // The exact test of store entry `entry`'s triangle within the current
  // best (the triangle the ray leaves is never met again).
  std::optional<double> TestCover(uint32_t entry, ElementId id) const {
    if (id == ray.leaves) return std::nullopt;
    const std::array<Vec3, 3> v = store->TriangleVerts(entry);
    auto h = IntersectTriangle(ray.origin, ray.dir, v[0], v[1], v[2], ray.tmin,
                               std::min(ray.tmax, best_t));
    if (!h) return std::nullopt;
    return h->t;
  }
  // The element test of table entry `entry` within the current best.
  std::optional<ElementHit> Test(uint32_t entry, ElementId id) const {
    RaySegment r = ray;
    r.tmax = std::min(r.tmax, best_t);
    if (store->kind(entry) == ElementKind::kSphere)  // the most common analytic test, no Element
      return IntersectSphereElement(store->sphere_center(entry), store->sphere_radius(entry), id,
                                    r);
    return IntersectElement(store->Get(entry), id, r);
  }
  bool Beats(double t, ElementId id) const { return t < best_t || (t == best_t && id < best); }
  // A group's members are far apart in the store: their misses overlap.
  void Prefetch(absl::Span<const uint32_t> group) const {
    if (group.size() < 2) return;
    for (uint32_t member : group) {
      const uint32_t entry = Current(member);
      if (entry != EntryView::kGone) store->PrefetchEntry(entry);
    }
    for (uint32_t member : group) {
      const uint32_t entry = Current(member);
      if (entry != EntryView::kGone) store->PrefetchAnalytic(entry);
    }
  }
};

// Extends Embree's context with the lanes of the query. Embree passes it
// back to our callbacks.
struct ElementIntersector::Context {
  RTCIntersectContext rtc;  // first member: Embree sees only this part
  Lane* lanes;
  Lane& lane(RTCRayN* ray, unsigned n, unsigned i) const { return lanes[RTCRayN_id(ray, n, i)]; }
};

ElementIntersector::~ElementIntersector() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
  for (const auto& [p, bytes] : cover_maps_) munmap(p, bytes);
}

// The triangles' covers (pieces along their longest edges, widened by
// the float error of where rays may meet them) into one Embree geometry.
absl::Status ElementIntersector::AddTriangleCovers(const std::vector<uint32_t>& entries) {
  ElementIntersector* x = this;
  const ElementStore& elements = *elements_;
  RTCDevice dev = device_->get();
  // Covers are made once, then copied into Embree's buffer and freed
  // before the BVH is built (whose scratch is the build's peak). Each
  // core makes the covers of a contiguous part of the entries; joined
  // in order, they are the one-pass covers exactly.
  const size_t parts = std::clamp<size_t>(std::thread::hardware_concurrency(), 1,
                                          std::max<size_t>(1, entries.size() / 65536));
  // Each core's covers, extent and owners on cache lines of their own:
  // they change with every cover, and sharing a line with the other
  // core's made two cores slower than one (the 1M mesh's covers: 0.17 s
  // on two, 0.115 s on one).
  struct alignas(64) Part {
    CoverFloats covers;
    CoverExtent extent;
    std::vector<uint32_t> owners;
  };
  std::vector<Part> part_of(parts);
  auto make = [&](size_t part) {
    const size_t begin = entries.size() * part / parts, end = entries.size() * (part + 1) / parts;
    Part& p = part_of[part];
    // By the whole set's size: with many cores the parts are small even
    // when the set is large.
    p.covers.set_huge(entries.size() * kFloatsPerCover * sizeof(float) >= kHugeArrayFrom);
    p.owners.reserve(end - begin);
    for (size_t k = begin; k < end; ++k) {
      const uint32_t entry = entries[k];
      if (elements.kind(entry) != ElementKind::kTriangle) continue;
      for (int i = AppendPieces(elements.TriangleVerts(entry), x->ray_reach_, p.covers, p.extent);
           i > 0; --i)
        p.owners.push_back(entry);
    }
  };
  {
    std::vector<std::thread> helpers;
    for (size_t part = 1; part < parts; ++part) helpers.emplace_back(make, part);
    make(0);
    for (std::thread& t : helpers) t.join();
  }
  for (const Part& p : part_of)
    if (p.covers.out_of_memory())
      return absl::ResourceExhaustedError(
          absl::StrCat("intersector: no memory for the covers of ", entries.size(), " elements"));
  size_t total = 0;
  for (const Part& p : part_of) total += p.owners.size();
  x->cover_owner_.reserve(total);
  for (Part& p : part_of) {
    x->cover_owner_.insert(x->cover_owner_.end(), p.owners.begin(), p.owners.end());
    std::vector<uint32_t>().swap(p.owners);
    x->max_cover_mag_ = std::max(x->max_cover_mag_, p.extent.magnitude);
    x->cover_slack_ = std::max(x->cover_slack_, p.extent.slack);
  }
  const size_t n = x->cover_owner_.size();
  if (n > 0) {
    // 2 MiB-aligned maps (MapHuge), on huge pages when the vertices reach
    // kHugeArrayFrom; Embree reads a vertex as four floats, so the last
    // one has room past it.
    const size_t vert_used = kFloatsPerCover * n * sizeof(float) + 16;
    const size_t vert_bytes = RoundedToHugePages(vert_used);
    const size_t idx_bytes = RoundedToHugePages(3 * n * sizeof(unsigned));
    // The indices are read with the vertices: on huge pages when they are.
    const bool huge = vert_used >= kHugeArrayFrom;
    auto* verts = static_cast<float*>(MapHuge(vert_bytes, huge));
    if (verts != nullptr) x->cover_maps_.emplace_back(verts, vert_bytes);
    auto* idx = static_cast<unsigned*>(MapHuge(idx_bytes, huge));
    if (idx != nullptr) x->cover_maps_.emplace_back(idx, idx_bytes);
    if (verts == nullptr || idx == nullptr)
      return absl::ResourceExhaustedError(
          absl::StrCat("intersector: no memory for the buffers of ", n, " covers"));
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, verts, 0,
                               3 * sizeof(float), 3 * n);
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, idx, 0,
                               3 * sizeof(unsigned), n);
    x->cover_verts_ = verts;  // kept with the scene
    for (Part& p : part_of) verts = p.covers.MoveTo(verts);
    for (size_t i = 0; i < 3 * n; ++i) idx[i] = static_cast<unsigned>(i);
    rtcSetGeometryIntersectFilterFunction(g, &ElementIntersector::TriangleFilter);
    rtcSetGeometryOccludedFilterFunction(g, &ElementIntersector::TriangleOccludedFilter);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(x->scene_, g, kTriangleGeom);
    rtcReleaseGeometry(g);
  }
  return absl::OkStatus();
}

// Spheres and boxes, one Embree user geometry of our exact tests.
void ElementIntersector::AddAnalytic(const std::vector<uint32_t>& entries) {
  ElementIntersector* x = this;
  const ElementStore& elements = *elements_;
  RTCDevice dev = device_->get();
  for (uint32_t entry : entries)
    if (elements.kind(entry) != ElementKind::kTriangle) x->analytic_.push_back(entry);
  x->analytic_.shrink_to_fit();
  if (x->analytic_.size() >= kAnalyticGroupFrom) {
    // Groups of neighbours: in the order of their centres' Morton codes.
    Box all;
    for (uint32_t entry : x->analytic_) all.Extend(elements.Bounds(entry));
    const Vec3 extent = glm::max(all.hi - all.lo, Vec3(1e-300));
    std::vector<std::pair<uint64_t, uint32_t>> order(x->analytic_.size());
    for (size_t i = 0; i < order.size(); ++i) {
      const Vec3 q = (elements.Bounds(x->analytic_[i]).Center() - all.lo) / extent;
      uint64_t code = 0;
      for (int a = 0; a < 3; ++a) {
        const uint64_t v = static_cast<uint64_t>(std::clamp(q[a], 0.0, 1.0) * 2097151.0);
        for (int bit = 0; bit < 21; ++bit) code |= ((v >> bit) & 1) << (3 * bit + a);
      }
      order[i] = {code, x->analytic_[i]};
    }
    std::sort(order.begin(), order.end());
    for (size_t i = 0; i < order.size(); ++i) x->analytic_[i] = order[i].second;
    x->analytic_group_ = kAnalyticGroup;
  }
  if (!x->analytic_.empty()) {
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_USER);
    rtcSetGeometryUserPrimitiveCount(
        g,
        static_cast<unsigned>((x->analytic_.size() + x->analytic_group_ - 1) / x->analytic_group_));
    rtcSetGeometryUserData(g, x);
    rtcSetGeometryBoundsFunction(g, &ElementIntersector::AnalyticBounds, x);
    rtcSetGeometryIntersectFunction(g, &ElementIntersector::AnalyticIntersect);
    rtcSetGeometryOccludedFunction(g, &ElementIntersector::AnalyticOccluded);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(x->scene_, g, kAnalyticGeom);
    rtcReleaseGeometry(g);
  }
}

absl::StatusOr<std::unique_ptr<ElementIntersector>> ElementIntersector::Build(
    std::shared_ptr<EmbreeDevice> device, const ElementStore& elements,
    std::vector<uint32_t> entries, double ray_reach) {
  std::unique_ptr<ElementIntersector> x(new ElementIntersector());
  if (!(ray_reach >= 0) || !std::isfinite(ray_reach))
    return absl::InvalidArgumentError(
        absl::StrCat("intersector: ray reach ", ray_reach, " is not finite and >= 0"));
  x->device_ = std::move(device);
  x->elements_ = &elements;
  x->entry_count_ = entries.size();
  RTCDevice dev = x->device_->get();
  size_t triangles = 0;
  for (uint32_t entry : entries) {
    if (entry >= elements.size())
      return absl::InvalidArgumentError(
          absl::StrCat("intersector: entry ", entry, " out of range"));
    x->bounds_.Extend(elements.Bounds(entry));
    if (elements.kind(entry) == ElementKind::kTriangle) ++triangles;
  }
  x->ray_reach_ = ray_reach > 0 ? ray_reach : 3 * MaxAbs(x->bounds_);
  if (!x->bounds_.Empty() && !(MaxAbs(x->bounds_) + x->ray_reach_ < 1e37))
    return absl::InvalidArgumentError(absl::StrCat("intersector: coordinates up to ",
                                                   MaxAbs(x->bounds_),
                                                   " are beyond the float range Embree traverses"));
  x->scene_ = rtcNewScene(dev);
  // Compact: Embree's leaves index the cover buffer instead of copying
  // each triangle, and the build needs no scratch beyond what it keeps
  // (1M-triangle mesh: Embree's peak 122 MB instead of 185 MB, for about
  // 10 % more trace time; tests/bench/README.md, big scenes).
  rtcSetSceneFlags(x->scene_, RTC_SCENE_FLAG_ROBUST | RTC_SCENE_FLAG_COMPACT);
  rtcSetSceneBuildQuality(x->scene_, RTC_BUILD_QUALITY_HIGH);

  if (triangles > 0) TR_RETURN_IF_ERROR(x->AddTriangleCovers(entries));
  x->AddAnalytic(entries);
  HandoffRelease(x.get());  // AnalyticBounds runs on Embree's TBB workers
  rtcCommitScene(x->scene_);
  HandoffAcquire(x.get());
  if (absl::Status st = x->device_->TakeError(); !st.ok()) return st;
  return x;
}

void ElementIntersector::TriangleFilter(const RTCFilterFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<const Context*>(args->context);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    Lane& lane = ctx->lane(args->ray, args->N, i);
    const unsigned prim = RTCHitN_primID(args->hit, args->N, i);
    const uint32_t entry = lane.Current(lane.self->cover_owner_[prim]);
    if (entry == EntryView::kGone) {
      args->valid[i] = 0;
      continue;
    }
    const ElementId id = lane.store->id(entry);
    float& tfar = RTCRayN_tfar(args->ray, args->N, i);  // the candidate's float t
    const auto t = lane.TestCover(entry, id);
    if (!t || tfar > lane.FloatLimit(*t, lane.CoverMag(prim)) || !lane.Beats(*t, id)) {
      args->valid[i] = 0;  // Embree restores the previous culling distance
      continue;
    }
    lane.best_t = *t;
    lane.best = id;
    lane.best_entry = entry;
    lane.found = true;
    tfar = lane.CullLimit(*t);  // kept: Embree culls by it from now on
  }
}

void ElementIntersector::TriangleOccludedFilter(const RTCFilterFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<const Context*>(args->context);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    const Lane& lane = ctx->lane(args->ray, args->N, i);
    const unsigned prim = RTCHitN_primID(args->hit, args->N, i);
    const float tfar = RTCRayN_tfar(args->ray, args->N, i);
    const uint32_t entry = lane.Current(lane.self->cover_owner_[prim]);
    if (entry == EntryView::kGone) {
      args->valid[i] = 0;
      continue;
    }
    const auto t = lane.TestCover(entry, lane.store->id(entry));
    if (!t || tfar > lane.FloatLimit(*t, lane.CoverMag(prim))) args->valid[i] = 0;
  }
}

void ElementIntersector::AnalyticBounds(const RTCBoundsFunctionArguments* args) {
  auto* self = static_cast<const ElementIntersector*>(args->geometryUserPtr);
  HandoffAcquire(self);
  RTCBounds* o = args->bounds_o;
  o->lower_x = o->lower_y = o->lower_z = INFINITY;
  o->upper_x = o->upper_y = o->upper_z = -INFINITY;
  for (uint32_t entry : self->Group(args->primID)) {
    const Box b = self->elements_->Bounds(entry);
    const double m = kCoverMargin * (MaxAbs(b) + self->ray_reach_);
    o->lower_x = std::min(o->lower_x, RoundDown(b.lo.x - m));
    o->lower_y = std::min(o->lower_y, RoundDown(b.lo.y - m));
    o->lower_z = std::min(o->lower_z, RoundDown(b.lo.z - m));
    o->upper_x = std::max(o->upper_x, RoundUp(b.hi.x + m));
    o->upper_y = std::max(o->upper_y, RoundUp(b.hi.y + m));
    o->upper_z = std::max(o->upper_z, RoundUp(b.hi.z + m));
  }
  HandoffRelease(self);
}

void ElementIntersector::AnalyticIntersect(const RTCIntersectFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<const Context*>(args->context);
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, args->N);
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, args->N);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    Lane& lane = ctx->lane(ray, args->N, i);
    lane.Prefetch(lane.self->Group(args->primID));
    for (uint32_t member : lane.self->Group(args->primID)) {
      const uint32_t entry = lane.Current(member);
      if (entry == EntryView::kGone) continue;
      const ElementId id = lane.store->id(entry);
      const auto h = lane.Test(entry, id);
      if (!h || !lane.Beats(h->t, id)) continue;
      lane.best_t = h->t;
      lane.best = id;
      lane.best_entry = entry;
      lane.found = true;
      RTCRayN_tfar(ray, args->N, i) = lane.CullLimit(h->t);
      RTCHitN_geomID(hit, args->N, i) = args->geomID;
      RTCHitN_primID(hit, args->N, i) = args->primID;
      RTCHitN_u(hit, args->N, i) = RTCHitN_v(hit, args->N, i) = 0;
    }
  }
}

void ElementIntersector::AnalyticOccluded(const RTCOccludedFunctionNArguments* args) {
  auto* ctx = reinterpret_cast<const Context*>(args->context);
  for (unsigned i = 0; i < args->N; ++i) {
    if (args->valid[i] == 0) continue;
    const Lane& lane = ctx->lane(args->ray, args->N, i);
    lane.Prefetch(lane.self->Group(args->primID));
    for (uint32_t member : lane.self->Group(args->primID)) {
      const uint32_t entry = lane.Current(member);
      if (entry == EntryView::kGone) continue;
      if (lane.Test(entry, lane.store->id(entry))) {
        RTCRayN_tfar(args->ray, args->N, i) = -INFINITY;
        break;
      }
    }
  }
}

void ElementIntersector::FillRtcRay(const RaySegment& r, RTCRay& ray) {
  const Vec3 o = r.origin + FloatBase(r) * r.dir;
  ray.org_x = static_cast<float>(o.x);
  ray.org_y = static_cast<float>(o.y);
  ray.org_z = static_cast<float>(o.z);
  ray.dir_x = static_cast<float>(r.dir.x);
  ray.dir_y = static_cast<float>(r.dir.y);
  ray.dir_z = static_cast<float>(r.dir.z);
  ray.tnear = 0;
  ray.tfar = INFINITY;
  ray.mask = 0xFFFFFFFFu;
  ray.time = 0;
  ray.flags = 0;
}

Hit ElementIntersector::Nearest(const RaySegment& r, double best_t, ElementId best,
                                EntryView view) const {
  if (entry_count_ == 0 || !(r.tmax > r.tmin)) return Hit{};
  Lane lane;
  lane.Init(this, r, view);
  lane.best_t = best_t;
  lane.best = best;
  Context ctx;
  ctx.lanes = &lane;
  rtcInitIntersectContext(&ctx.rtc);
  RTCRayHit rh;
  FillRtcRay(r, rh.ray);
  rh.ray.tfar = lane.CullLimit(std::min(r.tmax, best_t));
  rh.ray.id = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_, &ctx.rtc, &rh);
  if (!lane.found) return Hit{};
  return Hit{lane.best_t, lane.best, lane.best_entry};
}

bool ElementIntersector::Occluded(const RaySegment& r, EntryView view) const {
  if (entry_count_ == 0 || !(r.tmax > r.tmin)) return false;
  Lane lane;
  lane.Init(this, r, view);
  lane.ray.tmax = std::nextafter(r.tmax, -kInfinity);  // the open end
  Context ctx;
  ctx.lanes = &lane;
  rtcInitIntersectContext(&ctx.rtc);
  RTCRay ray;
  FillRtcRay(r, ray);
  ray.tfar = lane.CullLimit(lane.ray.tmax);
  ray.id = 0;
  rtcOccluded1(scene_, &ctx.rtc, &ray);
  return ray.tfar < 0;
}

namespace {
// Lane k of a packet: Embree's float ray for `r`, culled at `tfar`.
void SetLane(const RaySegment& r, float tfar, unsigned k, RTCRay8& p) {
  RTCRay one;
  ElementIntersector::FillRtcRay(r, one);
  p.org_x[k] = one.org_x, p.org_y[k] = one.org_y, p.org_z[k] = one.org_z;
  p.dir_x[k] = one.dir_x, p.dir_y[k] = one.dir_y, p.dir_z[k] = one.dir_z;
  p.tnear[k] = one.tnear, p.tfar[k] = tfar, p.time[k] = one.time;
  p.mask[k] = one.mask, p.flags[k] = one.flags, p.id[k] = k;
}
}  // namespace

bool ElementIntersector::StartLane(const RaySegment& r, EntryView view, Lane& lane) const {
  if (entry_count_ == 0 || !(r.tmax > r.tmin)) return false;
  lane.Init(this, r, view);
  return true;
}

void ElementIntersector::NearestPacket(const RaySegment* rays, size_t n, const double* best_t,
                                       const ElementId* best, Hit* out, bool coherent,
                                       EntryView view) const {
  if (n == 1) {  // Embree's one-ray traversal: no packet to set up
    out[0] = Nearest(rays[0], best_t[0], best[0], view);
    return;
  }
  Lane lanes[kPacket];
  Context ctx;
  ctx.lanes = lanes;
  alignas(32) int valid[kPacket] = {};
  alignas(32) RTCRayHit8 rh;
  bool any = false;
  for (size_t k = 0; k < n; ++k) {
    out[k] = Hit{};
    const RaySegment& r = rays[k];
    if (!StartLane(r, view, lanes[k])) continue;
    lanes[k].best_t = best_t[k];
    lanes[k].best = best[k];
    SetLane(r, lanes[k].CullLimit(std::min(r.tmax, best_t[k])), static_cast<unsigned>(k), rh.ray);
    rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
    valid[k] = -1;
    any = true;
  }
  if (!any) return;
  rtcInitIntersectContext(&ctx.rtc);
  ctx.rtc.flags =
      coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
  rtcIntersect8(valid, scene_, &ctx.rtc, &rh);
  for (size_t k = 0; k < n; ++k)
    if (valid[k] != 0 && lanes[k].found)
      out[k] = Hit{lanes[k].best_t, lanes[k].best, lanes[k].best_entry};
}

void ElementIntersector::OccludedPacket(const RaySegment* rays, size_t n, bool* blocked,
                                        EntryView view) const {
  if (n == 1) {
    blocked[0] = Occluded(rays[0], view);
    return;
  }
  Lane lanes[kPacket];
  Context ctx;
  ctx.lanes = lanes;
  alignas(32) int valid[kPacket] = {};
  alignas(32) RTCRay8 p;
  bool any = false;
  for (size_t k = 0; k < n; ++k) {
    blocked[k] = false;
    const RaySegment& r = rays[k];
    if (!StartLane(r, view, lanes[k])) continue;
    lanes[k].ray.tmax = std::nextafter(r.tmax, -kInfinity);  // the open end
    SetLane(r, lanes[k].CullLimit(lanes[k].ray.tmax), static_cast<unsigned>(k), p);
    valid[k] = -1;
    any = true;
  }
  if (!any) return;
  rtcInitIntersectContext(&ctx.rtc);
  rtcOccluded8(valid, scene_, &ctx.rtc, &p);
  for (size_t k = 0; k < n; ++k) blocked[k] = valid[k] != 0 && p.tfar[k] < 0;
}

}  // namespace treeray
