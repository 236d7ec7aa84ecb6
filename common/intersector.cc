#include "common/intersector.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "common/primitives.h"

namespace treeray {

namespace {
constexpr unsigned kTriangleGeom = 0;
constexpr unsigned kAnalyticGeom = 1;

float RoundDown(double x) {
  float f = static_cast<float>(x);
  return static_cast<double>(f) > x ? std::nextafter(f, -INFINITY) : f;
}
float RoundUp(double x) {
  float f = static_cast<float>(x);
  return static_cast<double>(f) < x ? std::nextafter(f, INFINITY) : f;
}
}  // namespace

// Extends Embree's context with the double-precision ray and the running
// (t, id) best, for tie-breaking. Embree passes it back to our callbacks.
struct ElementIntersector::Context {
  RTCIntersectContext rtc;  // first member: Embree sees only this part
  const ElementIntersector* self;
  const RayQuery* query;
  float best_t;
  ElementId best;
  double best_t_exact;
};

ElementIntersector::~ElementIntersector() {
  if (scene_ != nullptr) rtcReleaseScene(scene_);
}

absl::StatusOr<std::unique_ptr<ElementIntersector>> ElementIntersector::Build(
    std::shared_ptr<EmbreeDevice> device, const std::vector<Element>& elements,
    std::vector<ElementId> ids, std::vector<ElementId> global_ids) {
  std::unique_ptr<ElementIntersector> x(new ElementIntersector());
  if (!global_ids.empty() && global_ids.size() != elements.size())
    return absl::InvalidArgumentError("intersector: global_ids must name every table entry");
  x->device_ = std::move(device);
  x->elements_ = &elements;
  x->ids_ = std::move(ids);
  x->global_ = std::move(global_ids);
  RTCDevice dev = x->device_->get();
  for (ElementId id : x->ids_) {
    if (id >= elements.size())
      return absl::InvalidArgumentError(absl::StrCat("intersector: element id ", id, " out of range"));
    const Element& e = elements[id];
    x->bounds_.Extend(e.Bounds());
    (e.kind == ElementKind::kTriangle ? x->triangle_ids_ : x->analytic_ids_).push_back(id);
  }
  x->scene_ = rtcNewScene(dev);
  rtcSetSceneFlags(x->scene_, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(x->scene_, RTC_BUILD_QUALITY_HIGH);

  if (!x->triangle_ids_.empty()) {
    const size_t n = x->triangle_ids_.size();
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* verts = static_cast<float*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), 3 * n));
    auto* idx = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
        g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), n));
    if (verts == nullptr || idx == nullptr) {
      rtcReleaseGeometry(g);
      return x->device_->TakeError();
    }
    for (size_t i = 0; i < n; ++i) {
      const Element& e = elements[x->triangle_ids_[i]];
      for (int k = 0; k < 3; ++k) {
        for (int a = 0; a < 3; ++a) verts[9 * i + 3 * k + a] = static_cast<float>(e.v[k][a]);
        idx[3 * i + k] = static_cast<unsigned>(3 * i + k);
      }
    }
    rtcSetGeometryIntersectFilterFunction(g, &ElementIntersector::TriangleFilter);
    rtcSetGeometryOccludedFilterFunction(g, &ElementIntersector::TriangleOccludedFilter);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(x->scene_, g, kTriangleGeom);
    rtcReleaseGeometry(g);
  }
  if (!x->analytic_ids_.empty()) {
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_USER);
    rtcSetGeometryUserPrimitiveCount(g, static_cast<unsigned>(x->analytic_ids_.size()));
    rtcSetGeometryUserData(g, x.get());
    rtcSetGeometryBoundsFunction(g, &ElementIntersector::AnalyticBounds, x.get());
    rtcSetGeometryIntersectFunction(g, &ElementIntersector::AnalyticIntersect);
    rtcSetGeometryOccludedFunction(g, &ElementIntersector::AnalyticOccluded);
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(x->scene_, g, kAnalyticGeom);
    rtcReleaseGeometry(g);
  }
  rtcCommitScene(x->scene_);
  if (absl::Status st = x->device_->TakeError(); !st.ok()) return st;
  return x;
}

void ElementIntersector::TriangleFilter(const RTCFilterFunctionNArguments* args) {
  if (args->valid[0] == 0) return;
  auto* ctx = reinterpret_cast<Context*>(args->context);
  const ElementId id = ctx->self->Global(ctx->self->triangle_ids_[RTCHitN_primID(args->hit, args->N, 0)]);
  const float t = RTCRayN_tfar(args->ray, args->N, 0);
  if (id == ctx->query->skip || (t == ctx->best_t && id > ctx->best)) {
    args->valid[0] = 0;
    return;
  }
  ctx->best_t = t;
  ctx->best = id;
  ctx->best_t_exact = t;
}

void ElementIntersector::TriangleOccludedFilter(const RTCFilterFunctionNArguments* args) {
  if (args->valid[0] == 0) return;
  auto* ctx = reinterpret_cast<Context*>(args->context);
  const ElementId id = ctx->self->Global(ctx->self->triangle_ids_[RTCHitN_primID(args->hit, args->N, 0)]);
  if (id == ctx->query->skip) args->valid[0] = 0;
}

void ElementIntersector::AnalyticBounds(const RTCBoundsFunctionArguments* args) {
  auto* self = static_cast<const ElementIntersector*>(args->geometryUserPtr);
  const Box b = (*self->elements_)[self->analytic_ids_[args->primID]].Bounds();
  RTCBounds* o = args->bounds_o;
  o->lower_x = RoundDown(b.lo.x);
  o->lower_y = RoundDown(b.lo.y);
  o->lower_z = RoundDown(b.lo.z);
  o->upper_x = RoundUp(b.hi.x);
  o->upper_y = RoundUp(b.hi.y);
  o->upper_z = RoundUp(b.hi.z);
}

namespace {
std::optional<double> AnalyticT(const Element& e, const RayQuery& q, double tmin, double tmax) {
  if (e.kind == ElementKind::kSphere)
    return IntersectSphere(q.origin, q.dir, e.v[0], e.radius, tmin, tmax);
  auto h = IntersectBox(q.origin, q.dir, e.v[0], e.v[1], tmin, tmax);
  if (!h) return std::nullopt;
  return h->t;
}
}  // namespace

void ElementIntersector::AnalyticIntersect(const RTCIntersectFunctionNArguments* args) {
  if (args->valid[0] == 0) return;
  auto* ctx = reinterpret_cast<Context*>(args->context);
  const ElementIntersector* self = ctx->self;
  const ElementId entry = self->analytic_ids_[args->primID];
  const ElementId id = self->Global(entry);
  RTCRayHit* rh = reinterpret_cast<RTCRayHit*>(args->rayhit);
  // Search up to the exact best so far (not Embree's float tfar).
  const double limit = std::min<double>(ctx->best_t_exact, ctx->query->tmax);
  auto t = AnalyticT((*self->elements_)[entry], *ctx->query, ctx->query->tmin, limit);
  if (!t) return;
  if (*t == ctx->best_t_exact && id > ctx->best) return;
  ctx->best_t_exact = *t;
  ctx->best_t = static_cast<float>(*t);
  ctx->best = id;
  rh->ray.tfar = RoundUp(*t);  // keep BVH culling conservative
  rh->hit.geomID = args->geomID;
  rh->hit.primID = args->primID;
  rh->hit.u = rh->hit.v = 0;
}

void ElementIntersector::AnalyticOccluded(const RTCOccludedFunctionNArguments* args) {
  if (args->valid[0] == 0) return;
  auto* ctx = reinterpret_cast<Context*>(args->context);
  const ElementIntersector* self = ctx->self;
  const ElementId entry = self->analytic_ids_[args->primID];
  auto t = AnalyticT((*self->elements_)[entry], *ctx->query, ctx->query->tmin, ctx->query->tmax);
  if (t) reinterpret_cast<RTCRay*>(args->ray)->tfar = -INFINITY;
}

void FillRtcRay(const RayQuery& q, RTCRay& ray) {
  ray.org_x = static_cast<float>(q.origin.x);
  ray.org_y = static_cast<float>(q.origin.y);
  ray.org_z = static_cast<float>(q.origin.z);
  ray.dir_x = static_cast<float>(q.dir.x);
  ray.dir_y = static_cast<float>(q.dir.y);
  ray.dir_z = static_cast<float>(q.dir.z);
  ray.tnear = static_cast<float>(q.tmin);
  ray.tfar = std::isinf(q.tmax) ? INFINITY : RoundUp(q.tmax);
  ray.mask = 0xFFFFFFFFu;
  ray.time = 0;
  ray.flags = 0;
}

Hit ElementIntersector::Nearest(const RayQuery& q) const {
  Hit hit;
  if (ids_.empty()) return hit;
  Context ctx;
  rtcInitIntersectContext(&ctx.rtc);
  ctx.self = this;
  ctx.query = &q;
  ctx.best_t = INFINITY;
  ctx.best = kNoElement;
  ctx.best_t_exact = kInfinity;
  RTCRayHit rh;
  FillRtcRay(q, rh.ray);
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;

  rtcIntersect1(scene_, &ctx.rtc, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return hit;
  if (rh.hit.geomID == kTriangleGeom) {
    hit.element = Global(triangle_ids_[rh.hit.primID]);
    hit.t = rh.ray.tfar;
    hit.u = rh.hit.u;
    hit.v = rh.hit.v;
  } else {
    hit.element = Global(analytic_ids_[rh.hit.primID]);
    hit.t = ctx.best_t_exact;
  }
  if (hit.t > q.tmax) return Hit{};  // float rounding past the interval
  return hit;
}

bool ElementIntersector::Occluded(const RayQuery& q) const {
  if (ids_.empty()) return false;
  Context ctx;
  rtcInitIntersectContext(&ctx.rtc);
  ctx.self = this;
  ctx.query = &q;
  RTCRay ray;
  FillRtcRay(q, ray);
  rtcOccluded1(scene_, &ctx.rtc, &ray);
  return ray.tfar < 0;
}

}  // namespace treeray
