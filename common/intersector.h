// Nearest-hit and any-hit queries over exactly the elements one node holds:
// Embree 3 proposes, double decides.
//
//  - Embree traverses a float copy of the elements and proposes
//    candidates: triangles as float "covers" (each triangle grown in its
//    plane by a margin larger than the float rounding of the ray and of
//    the vertices, or a pair of triangles around it when it is a sliver),
//    spheres and boxes as user geometry with bounds grown by the same
//    margin. A triangle large for its distance from the frame's origin
//    (a huge mirror or ground near the camera) is covered in pieces that
//    shrink towards the origin, so that each piece's float plane is as
//    precise as the rays that meet it. So every element the exact ray
//    meets is proposed, down to rays about 0.01 degrees off its plane
//    (except a hit within float error of the ray's own start).
//  - Every candidate is re-intersected in double from the element's own
//    double geometry and the double ray (common/surface_hit.h). Only that
//    decides: hit or miss, t, the barycentrics, and ties, which go to the
//    smaller element id (SCENE_FORMAT.md).
//  - What a candidate is allowed to be is a function of the ray and the
//    element alone (never of what else this node holds or found first),
//    so a hit is the same on every slot and in every layout: Embree's
//    culling distance is the double best so far grown by a bound on the
//    float error of t, and a triangle candidate whose float t lies beyond
//    that bound of its own double t is refused outright.
#pragma once

#include <embree3/rtcore.h>

#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/element_store.h"
#include "common/embree_device.h"
#include "common/geometry.h"
#include "common/surface_hit.h"

namespace treeray {

struct Hit {
  static constexpr uint32_t kNoEntry = 0xFFFFFFFFu;
  double t = kInfinity;
  ElementId element = kNoElement;
  // Where the element is in the store the query read, so that shading
  // finds it without a search by id.
  uint32_t entry = kNoEntry;
  bool valid() const { return element != kNoElement; }
};

// Where a query reads the entries an intersector was built over. One kept
// across a slot's edits (common/slot_intersector.h) is queried against the
// slot's store now, whose geometry of a kept entry is the one it was built
// from, bit for bit: its entry i is `current[i]` there, with the id it has
// now, or kGone when it was removed since.
struct EntryView {
  static constexpr uint32_t kGone = 0xFFFFFFFFu;
  const ElementStore* store = nullptr;  // null: the store it was built over
  const uint32_t* current = nullptr;    // null: entry i is entry i
};

class ElementIntersector {
 public:
  // Builds over the entries `entries` of `elements`, which must outlive
  // the result; hits report and ties break on each entry's scene id
  // (ElementStore::id). `ray_reach` bounds |origin| + t of the rays that
  // will be traced (0: three times the largest coordinate of these
  // elements, right when they are the whole scene and the camera is at the
  // origin); it sets the float margin of the proposals.
  static absl::StatusOr<std::unique_ptr<ElementIntersector>> Build(
      std::shared_ptr<EmbreeDevice> device, const ElementStore& elements,
      std::vector<uint32_t> entries, double ray_reach = 0);
  ~ElementIntersector();
  ElementIntersector(const ElementIntersector&) = delete;
  ElementIntersector& operator=(const ElementIntersector&) = delete;

  // The nearest hit in (tmin, tmax] that beats (best_t, best) in (t, id)
  // order; invalid when none does.
  Hit Nearest(const RaySegment& ray, double best_t = kInfinity, ElementId best = kNoElement,
              EntryView view = {}) const;
  // Whether any element lies on the open interval (tmin, tmax).
  bool Occluded(const RaySegment& ray, EntryView view = {}) const;

  // The same for up to kPacket rays at once, traced as one Embree packet
  // (`coherent`: neighbouring camera rays); each answer equals the one-ray
  // query's.
  static constexpr size_t kPacket = 8;  // AVX2's width
  void NearestPacket(const RaySegment* rays, size_t n, const double* best_t, const ElementId* best,
                     Hit* out, bool coherent, EntryView view = {}) const;
  void OccludedPacket(const RaySegment* rays, size_t n, bool* blocked, EntryView view = {}) const;

  // Spheres and boxes: Embree's BVH costs about 70 bytes a primitive (1e6
  // spheres: 71 MB), so from kAnalyticGroupFrom of them on, one Embree
  // primitive is a group of kAnalyticGroup neighbours (in Morton order)
  // whose exact tests run one after another. The hits are the same, since
  // the nearest is decided in (t, id) order; the trace is slower (1e6
  // spheres: 1.7x), which is why small sets are not grouped.
  static constexpr size_t kAnalyticGroup = 4;
  static constexpr size_t kAnalyticGroupFrom = size_t{1} << 18;

  size_t size() const { return entry_count_; }
  const Box& bounds() const { return bounds_; }
  // The reach the float margins were made for (given, or derived).
  double ray_reach() const { return ray_reach_; }
  // Float triangles Embree traverses (covers and their pieces).
  size_t cover_count() const { return cover_owner_.size(); }
  // The Embree scene, for benchmarks that trace the same rays raw.
  RTCScene rtc_scene() const { return scene_; }
  // Embree's float ray for `ray` (origin pulled back, see intersector.cc).
  static void FillRtcRay(const RaySegment& ray, RTCRay& out);

 private:
  struct Lane;
  struct Context;
  ElementIntersector() = default;
  // Build's steps: the triangles' covers, and the analytic elements.
  absl::Status AddTriangleCovers(const std::vector<uint32_t>& entries);
  void AddAnalytic(const std::vector<uint32_t>& entries);
  // Sets up `lane` for `r`; false when the ray can meet nothing here.
  bool StartLane(const RaySegment& r, EntryView view, Lane& lane) const;
  static void TriangleFilter(const RTCFilterFunctionNArguments* args);
  static void TriangleOccludedFilter(const RTCFilterFunctionNArguments* args);
  static void AnalyticBounds(const RTCBoundsFunctionArguments* args);
  static void AnalyticIntersect(const RTCIntersectFunctionNArguments* args);
  static void AnalyticOccluded(const RTCOccludedFunctionNArguments* args);

  std::shared_ptr<EmbreeDevice> device_;
  // The store built over: read while building, and by queries without a view.
  const ElementStore* elements_ = nullptr;
  size_t entry_count_ = 0;
  // Embree triangle primID -> store entry. A candidate reads its owner's
  // double vertices from the store's shared buffers.
  std::vector<uint32_t> cover_owner_;
  // The covers' float vertices (9 per cover) and indexes, shared with
  // Embree and unmapped with the intersector; the vertices' largest
  // magnitude, and their largest slack (intersector.cc): what refusal and
  // culling allow for.
  const float* cover_verts_ = nullptr;
  std::vector<std::pair<void*, size_t>> cover_maps_;
  double max_cover_mag_ = 0;
  double cover_slack_ = 0;
  // Spheres and boxes, by store entry; grouped (kAnalyticGroup) in Morton
  // order when there are enough.
  std::vector<uint32_t> analytic_;
  size_t analytic_group_ = 1;
  // Embree primID -> its entries.
  absl::Span<const uint32_t> Group(unsigned prim) const {
    const size_t first = prim * analytic_group_;
    return absl::Span<const uint32_t>(analytic_.data() + first,
                                      std::min(analytic_group_, analytic_.size() - first));
  }
  double ray_reach_ = 0;
  Box bounds_;
  RTCScene scene_ = nullptr;
};

}  // namespace treeray
