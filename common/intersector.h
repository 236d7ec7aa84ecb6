// Nearest-hit and any-hit queries over exactly the elements one node holds,
// built on Embree 3 (triangles natively, spheres and boxes as user
// geometry intersected in double precision).
//
// What Embree guarantees and what we add:
//  - RTC_SCENE_FLAG_ROBUST makes Embree's triangle test watertight along
//    shared edges; Embree itself computes in float.
//  - Embree does NOT say which of several hits at exactly the same t it
//    keeps (it depends on BVH order). SCENE_FORMAT.md asks for the smaller
//    element id, so every candidate goes through our filter (triangles) or
//    intersect callback (spheres, boxes), which keep (t, element id)
//    lexicographically smallest. Embree presents a candidate whose t equals
//    the current tfar (its test is t <= tfar), which makes this exact; the
//    unit test IntersectorTest.TieBreaksOnElementId checks that it holds.
//  - Self-intersection: a ray that leaves a triangle skips that triangle
//    (a plane cannot be hit twice) and starts slightly off the surface
//    (see shading.cc); spheres and boxes are solved in double from the
//    offset origin.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include <embree3/rtcore.h>

#include "absl/status/statusor.h"
#include "common/embree_device.h"
#include "common/geometry.h"
#include "common/scene.h"

namespace treeray {

inline constexpr ElementId kNoElement = std::numeric_limits<ElementId>::max();

struct Hit {
  double t = kInfinity;
  ElementId element = kNoElement;
  float u = 0, v = 0;  // triangle barycentrics (Embree's: p = (1-u-v)v0 + u v1 + v v2)
  bool valid() const { return element != kNoElement; }
};

// A ray query in the node's local frame. `skip` is the element the ray
// leaves (kNoElement for primary rays).
struct RayQuery {
  Vec3 origin;
  Vec3 dir;
  double tmin = 0;
  double tmax = kInfinity;
  ElementId skip = kNoElement;
};

// Embree's float ray for `q` (tfar rounded up so the interval is kept).
void FillRtcRay(const RayQuery& q, RTCRay& ray);

class ElementIntersector {
 public:
  // Builds over the entries `ids` of `elements`, which must outlive the
  // result. A node's table holds only its own elements: then `global_ids`
  // gives each entry's scene element id, which hits report and ties break
  // on (empty = the entry index is the id).
  static absl::StatusOr<std::unique_ptr<ElementIntersector>> Build(
      std::shared_ptr<EmbreeDevice> device, const std::vector<Element>& elements,
      std::vector<ElementId> ids, std::vector<ElementId> global_ids = {});
  ~ElementIntersector();
  ElementIntersector(const ElementIntersector&) = delete;
  ElementIntersector& operator=(const ElementIntersector&) = delete;

  Hit Nearest(const RayQuery& q) const;
  bool Occluded(const RayQuery& q) const;

  size_t size() const { return ids_.size(); }
  const Box& bounds() const { return bounds_; }
  // The Embree scene, for benchmarks that trace the same rays raw.
  RTCScene rtc_scene() const { return scene_; }

 private:
  struct Context;
  ElementIntersector() = default;
  static void TriangleFilter(const RTCFilterFunctionNArguments* args);
  static void TriangleOccludedFilter(const RTCFilterFunctionNArguments* args);
  static void AnalyticBounds(const RTCBoundsFunctionArguments* args);
  static void AnalyticIntersect(const RTCIntersectFunctionNArguments* args);
  static void AnalyticOccluded(const RTCOccludedFunctionNArguments* args);

  std::shared_ptr<EmbreeDevice> device_;
  const std::vector<Element>* elements_ = nullptr;
  std::vector<ElementId> ids_;
  std::vector<ElementId> global_;        // table entry -> element id; empty = identity
  std::vector<ElementId> triangle_ids_;  // Embree primID -> table entry
  std::vector<ElementId> analytic_ids_;  // spheres and boxes
  ElementId Global(ElementId entry) const { return global_.empty() ? entry : global_[entry]; }
  Box bounds_;
  RTCScene scene_ = nullptr;
};

}  // namespace treeray
