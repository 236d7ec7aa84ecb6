#include "cluster/scene_wire.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "cluster/record_codec.h"
#include "common/status_macros.h"

namespace treeray {
namespace {

absl::Status Bad(const std::string& what) { return absl::InvalidArgumentError(what); }

bool Finite(const Vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

absl::StatusOr<Vec3> FiniteVec(const wire::Vec3& v, const std::string& what) {
  const Vec3 out = FromWire(v);
  if (!Finite(out)) return Bad(absl::StrCat(what, ": not a finite vector"));
  return out;
}

}  // namespace

void ToWire(const Vec3& v, wire::Vec3& out) {
  out.set_x(v.x);
  out.set_y(v.y);
  out.set_z(v.z);
}

Vec3 FromWire(const wire::Vec3& v) { return {v.x(), v.y(), v.z()}; }

void ToWire(const Box& b, wire::Box& out) {
  if (b.Empty()) {
    out.set_empty(true);
    return;
  }
  ToWire(b.lo, *out.mutable_lo());
  ToWire(b.hi, *out.mutable_hi());
}

absl::StatusOr<Box> FromWire(const wire::Box& b, const char* what) {
  if (b.empty()) return Box();
  Box out;
  out.lo = FromWire(b.lo());
  out.hi = FromWire(b.hi());
  if (!Finite(out.lo) || !Finite(out.hi) || out.lo.x > out.hi.x || out.lo.y > out.hi.y ||
      out.lo.z > out.hi.z)
    return Bad(absl::StrCat(what, ": not a finite box with lo <= hi"));
  return out;
}

// Element record (little-endian, varint = protobuf base-128):
//   u8 flags   bits 0-1 kind (triangle, sphere, box), 2 smooth, 3 flipped,
//              4 textured (triangles only)
//   varint id, varint material, varint object
//   f64 x3 per point: triangle 3, sphere 1 (the centre), box 2 (min, max)
//   sphere: f64 radius
//   smooth: f64 x9, the corners' normals
//   textured: f32 x6, the corners' texture coordinates (u, v)
namespace {
enum ElementFlag : uint8_t {
  kKindMask = 0x3,
  kSmooth = 1 << 2,
  kFlipped = 1 << 3,
  kTextured = 1 << 4,
  kElementKnown = 0x1F
};
int Points(ElementKind k) {
  return k == ElementKind::kTriangle ? 3 : k == ElementKind::kBox ? 2 : 1;
}
}  // namespace

void ElementBatchWriter::Add(ElementId id, const Element& e) {
  const uint8_t flags =
      static_cast<uint8_t>(static_cast<uint8_t>(e.kind) | (e.smooth ? kSmooth : 0) |
                           (e.flip_normal ? kFlipped : 0) | (e.has_uv ? kTextured : 0));
  records_.push_back(static_cast<char>(flags));
  PutVarint(records_, id);
  PutVarint(records_, e.material);
  PutVarint(records_, e.object);
  for (int k = 0; k < Points(e.kind); ++k) PutVec3(records_, e.v[k], /*wide=*/true);
  if (e.kind == ElementKind::kSphere) PutRaw<double>(records_, e.radius);
  if (e.smooth)
    for (int k = 0; k < 3; ++k) PutVec3(records_, e.n[k], /*wide=*/true);
  if (e.has_uv)
    for (const TexCoord& c : e.uv)
      for (float x : c) PutRaw<float>(records_, x);
  ++count_;
}

wire::ElementBatch ElementBatchWriter::Take() {
  wire::ElementBatch b;
  b.set_records(std::move(records_));
  b.set_count(count_);
  records_.clear();
  count_ = 0;
  return b;
}

absl::Status DecodeElements(
    const wire::ElementBatch& batch, uint32_t element_count, size_t material_count,
    const std::function<absl::Status(ElementId, const Element&, absl::string_view)>& add) {
  RecordReader in(batch.records());
  uint32_t i = 0;
  for (; !in.done(); ++i) {
    const char* start = in.position();
    uint8_t flags = 0;
    uint32_t id = 0, material = 0, object = 0;
    if (!in.U8(flags) || !in.Varint32(id) || !in.Varint32(material) || !in.Varint32(object))
      return Bad(absl::StrCat("elements[", i, "]: record is truncated"));
    // Made only for an error: a batch holds thousands of good records.
    struct Where {
      uint32_t id;
      operator std::string() const { return absl::StrCat("element ", id); }
    } const where{id};
    if ((flags & ~kElementKnown) != 0 ||
        (flags & kKindMask) > static_cast<uint8_t>(ElementKind::kBox))
      return Bad(absl::StrCat(std::string(where), ": unknown flags ", static_cast<int>(flags)));
    if ((flags & kTextured) != 0 &&
        (flags & kKindMask) != static_cast<uint8_t>(ElementKind::kTriangle))
      return Bad(absl::StrCat(std::string(where), ": only a triangle has texture coordinates"));
    if (id >= element_count)
      return Bad(
          absl::StrCat(std::string(where), ": id out of range (", element_count, " elements)"));
    if (material >= material_count)
      return Bad(absl::StrCat(std::string(where), ": material ", material, " out of range"));
    Element e;
    e.kind = static_cast<ElementKind>(flags & kKindMask);
    e.material = material;
    e.object = object;
    e.smooth = (flags & kSmooth) != 0;
    e.flip_normal = (flags & kFlipped) != 0;
    for (int k = 0; k < Points(e.kind); ++k)
      if (!in.Vec(e.v[k], /*wide=*/true))
        return Bad(absl::StrCat(std::string(where), ": record is truncated"));
    for (int k = 0; k < Points(e.kind); ++k)
      if (!Finite(e.v[k])) return Bad(absl::StrCat(std::string(where), ": v: not finite"));
    if (e.kind == ElementKind::kSphere) {
      if (!in.Raw(e.radius)) return Bad(absl::StrCat(std::string(where), ": record is truncated"));
      if (!(std::isfinite(e.radius) && e.radius > 0))
        return Bad(absl::StrCat(std::string(where), ": radius: must be > 0"));
    }
    if (e.kind == ElementKind::kBox)
      for (int a = 0; a < 3; ++a)
        if (!(e.v[0][a] <= e.v[1][a]))
          return Bad(absl::StrCat(std::string(where), ": box: min above max"));
    if (e.smooth) {
      for (int k = 0; k < 3; ++k)
        if (!in.Vec(e.n[k], /*wide=*/true))
          return Bad(absl::StrCat(std::string(where), ": record is truncated"));
      for (int k = 0; k < 3; ++k)
        if (!Finite(e.n[k])) return Bad(absl::StrCat(std::string(where), ": n: not finite"));
    }
    e.has_uv = (flags & kTextured) != 0;
    if (e.has_uv)
      for (TexCoord& c : e.uv)
        for (float& x : c) {
          if (!in.Raw(x)) return Bad(absl::StrCat(std::string(where), ": record is truncated"));
          if (!std::isfinite(x)) return Bad(absl::StrCat(std::string(where), ": uv: not finite"));
        }
    if (absl::Status st =
            add(id, e, absl::string_view(start, static_cast<size_t>(in.position() - start)));
        !st.ok())
      return st;
  }
  if (i != batch.count())
    return Bad(absl::StrCat("element batch: ", i, " records, the batch says ", batch.count()));
  return absl::OkStatus();
}

void ToWire(const Material& m, wire::Material& out) {
  ToWire(m.diffuse, *out.mutable_diffuse());
  ToWire(m.specular, *out.mutable_specular());
  out.set_shininess(m.shininess);
  ToWire(m.reflect, *out.mutable_reflect());
  ToWire(m.transmit, *out.mutable_transmit());
  out.set_ior(m.ior);
  out.set_fresnel(m.fresnel);
  ToWire(m.emission, *out.mutable_emission());
  out.set_base_map(m.base_map == kNoTexture ? 0 : m.base_map + 1);
  out.set_emission_map(m.emission_map == kNoTexture ? 0 : m.emission_map + 1);
  out.set_base_map_diffuse_only(m.base_map_diffuse_only);
  for (const auto& [x, to] : {std::pair{&m.base_uv, out.mutable_base_uv()},
                              std::pair{&m.emission_uv, out.mutable_emission_uv()}})
    if (!x->identity()) to->Add(x->m.begin(), x->m.end());
}

namespace {
absl::StatusOr<UvTransform> UvFromWire(const google::protobuf::RepeatedField<double>& in,
                                       const std::string& where) {
  UvTransform x;
  if (in.empty()) return x;
  if (in.size() != 6) return Bad(absl::StrCat(where, ": ", in.size(), " numbers, not 6"));
  for (int i = 0; i < 6; ++i) {
    if (!(std::abs(in[i]) <= UvTransform::kLimit))
      return Bad(absl::StrCat(where, "[", i, "] is not finite or beyond 2^32"));
    x.m[static_cast<size_t>(i)] = in[i];
  }
  return x;
}
}  // namespace

absl::StatusOr<Material> FromWire(const wire::Material& in, int index) {
  const std::string where = absl::StrCat("materials[", index, "]");
  Material m;
  TR_ASSIGN_OR_RETURN(m.diffuse, FiniteVec(in.diffuse(), where + ".diffuse"));
  TR_ASSIGN_OR_RETURN(m.specular, FiniteVec(in.specular(), where + ".specular"));
  TR_ASSIGN_OR_RETURN(m.reflect, FiniteVec(in.reflect(), where + ".reflect"));
  TR_ASSIGN_OR_RETURN(m.transmit, FiniteVec(in.transmit(), where + ".transmit"));
  TR_ASSIGN_OR_RETURN(m.emission, FiniteVec(in.emission(), where + ".emission"));
  m.shininess = in.shininess();
  m.ior = in.ior();
  m.fresnel = in.fresnel();
  if (!std::isfinite(m.shininess) || !(std::isfinite(m.ior) && m.ior > 0))
    return Bad(where + ": shininess and ior must be finite, ior > 0");
  // Bounded by the configuration's texture count where it is read.
  m.base_map = in.base_map() == 0 ? kNoTexture : in.base_map() - 1;
  m.emission_map = in.emission_map() == 0 ? kNoTexture : in.emission_map() - 1;
  m.base_map_diffuse_only = in.base_map_diffuse_only();
  TR_ASSIGN_OR_RETURN(m.base_uv, UvFromWire(in.base_uv(), where + ".base_uv"));
  TR_ASSIGN_OR_RETURN(m.emission_uv, UvFromWire(in.emission_uv(), where + ".emission_uv"));
  return m;
}

void ToWire(const Light& l, wire::Light& out) {
  out.set_type(static_cast<wire::LightType>(l.type));
  ToWire(l.color, *out.mutable_color());
  out.set_falloff(static_cast<wire::Falloff>(l.falloff));
  ToWire(l.position, *out.mutable_position());
  ToWire(l.direction, *out.mutable_direction());
  ToWire(l.corner, *out.mutable_corner());
  ToWire(l.edge1, *out.mutable_edge1());
  ToWire(l.edge2, *out.mutable_edge2());
  out.set_samples(static_cast<uint32_t>(l.samples));
}

absl::StatusOr<Light> FromWire(const wire::Light& in, int index) {
  const std::string where = absl::StrCat("lights[", index, "]");
  if (!wire::LightType_IsValid(in.type())) return Bad(where + ": unknown type");
  if (!wire::Falloff_IsValid(in.falloff())) return Bad(where + ": unknown falloff");
  if (in.samples() < 1 || in.samples() > 1u << 20) return Bad(where + ": samples out of range");
  Light l;
  l.type = static_cast<Light::Type>(in.type());
  l.falloff = static_cast<Falloff>(in.falloff());
  l.samples = static_cast<int>(in.samples());
  TR_ASSIGN_OR_RETURN(l.color, FiniteVec(in.color(), where + ".color"));
  TR_ASSIGN_OR_RETURN(l.position, FiniteVec(in.position(), where + ".position"));
  TR_ASSIGN_OR_RETURN(l.direction, FiniteVec(in.direction(), where + ".direction"));
  TR_ASSIGN_OR_RETURN(l.corner, FiniteVec(in.corner(), where + ".corner"));
  TR_ASSIGN_OR_RETURN(l.edge1, FiniteVec(in.edge1(), where + ".edge1"));
  TR_ASSIGN_OR_RETURN(l.edge2, FiniteVec(in.edge2(), where + ".edge2"));
  return l;
}

void ToWire(const FrameSettings& s, wire::RenderSettings& out) {
  out.set_width(static_cast<uint32_t>(s.image.width));
  out.set_height(static_cast<uint32_t>(s.image.height));
  out.set_max_depth(static_cast<uint32_t>(s.render.max_depth));
  out.set_spp(static_cast<uint32_t>(s.render.spp));
  out.set_seed(s.render.seed);
  ToWire(s.render.background, *out.mutable_background());
  ToWire(s.render.ambient, *out.mutable_ambient());
  out.set_min_weight(s.render.min_weight);
  ToWire(s.camera.position, *out.mutable_camera_position());
  ToWire(s.camera.look_at, *out.mutable_camera_look_at());
  ToWire(s.camera.up, *out.mutable_camera_up());
  out.set_camera_vfov_deg(s.camera.vfov_deg);
  out.set_mode(s.mode == RecursionMode::kAccumulate ? wire::MODE_ACCUMULATE : wire::MODE_RETURN);
  out.set_sample_first(static_cast<uint32_t>(s.sample_first));
  out.set_sample_count(static_cast<uint32_t>(s.sample_count));
  out.set_pixel_first(s.pixel_first);
  out.set_pixel_count(s.pixel_count);
}

absl::StatusOr<FrameSettings> FromWire(const wire::RenderSettings& in) {
  FrameSettings s;
  if (in.width() < 1 || in.width() > 16384 || in.height() < 1 || in.height() > 16384)
    return Bad("settings: image size out of range 1..16384");
  if (in.spp() < 1 || in.spp() > 65536) return Bad("settings: spp out of range 1..65536");
  if (in.sample_count() > 0 && uint64_t{in.sample_first()} + in.sample_count() > in.spp())
    return Bad(absl::StrCat("settings: samples ", in.sample_first(), " + ", in.sample_count(),
                            " past spp ", in.spp()));
  if (in.max_depth() > 64) return Bad("settings: max_depth out of range 0..64");
  if (!wire::RecursionMode_IsValid(in.mode())) return Bad("settings: unknown recursion mode");
  s.image = {static_cast<int>(in.width()), static_cast<int>(in.height())};
  s.render.max_depth = static_cast<int>(in.max_depth());
  s.render.spp = static_cast<int>(in.spp());
  s.sample_first = static_cast<int>(in.sample_first());
  s.sample_count = static_cast<int>(in.sample_count());
  if (in.pixel_count() > 0 &&
      uint64_t{in.pixel_first()} + in.pixel_count() > uint64_t{in.width()} * in.height())
    return Bad(absl::StrCat("settings: pixels ", in.pixel_first(), " + ", in.pixel_count(),
                            " past the image's ", uint64_t{in.width()} * in.height()));
  s.pixel_first = in.pixel_first();
  s.pixel_count = in.pixel_count();
  s.render.seed = in.seed();
  TR_ASSIGN_OR_RETURN(s.render.background, FiniteVec(in.background(), "settings.background"));
  TR_ASSIGN_OR_RETURN(s.render.ambient, FiniteVec(in.ambient(), "settings.ambient"));
  s.render.min_weight = in.min_weight();
  if (!std::isfinite(s.render.min_weight)) return Bad("settings.min_weight: not finite");
  TR_ASSIGN_OR_RETURN(s.camera.position,
                      FiniteVec(in.camera_position(), "settings.camera.position"));
  TR_ASSIGN_OR_RETURN(s.camera.look_at, FiniteVec(in.camera_look_at(), "settings.camera.look_at"));
  TR_ASSIGN_OR_RETURN(s.camera.up, FiniteVec(in.camera_up(), "settings.camera.up"));
  s.camera.vfov_deg = in.camera_vfov_deg();
  if (!(s.camera.vfov_deg > 0 && s.camera.vfov_deg < 180))
    return Bad("settings.camera.vfov: out of range");
  s.mode = in.mode() == wire::MODE_ACCUMULATE ? RecursionMode::kAccumulate : RecursionMode::kReturn;
  return s;
}

void ToWire(const SlotCounters& c, wire::Counters& out) {
  for (uint64_t r : c.trace.rays) out.add_rays(r);
  out.set_hits(c.trace.hits);
  out.set_misses(c.trace.misses);
  out.set_shadow_blocked(c.trace.shadow_blocked);
  out.set_busy_seconds(c.busy_seconds);
  out.set_visits(c.visits);
  out.set_forwards(c.forwards);
  out.set_returns(c.returns);
  out.set_peak_waiting(c.peak_waiting);
  out.set_private_starts(c.private_starts);
  out.set_peak_inbox(c.peak_inbox);
  out.set_peak_queued_bytes(c.peak_queued_bytes);
  out.set_cpu_seconds(c.cpu_seconds);
  out.set_slot_cpu_seconds(c.slot_cpu_seconds);
  out.set_copy_tests(c.copy_tests);
}

SlotCounters FromWire(const wire::Counters& in) {
  SlotCounters c;
  for (int i = 0; i < kRayTypeCount && i < in.rays_size(); ++i) c.trace.rays[i] = in.rays(i);
  c.trace.hits = in.hits();
  c.trace.misses = in.misses();
  c.trace.shadow_blocked = in.shadow_blocked();
  c.busy_seconds = in.busy_seconds();
  c.visits = in.visits();
  c.forwards = in.forwards();
  c.returns = in.returns();
  c.peak_waiting = in.peak_waiting();
  c.private_starts = in.private_starts();
  c.peak_inbox = in.peak_inbox();
  c.peak_queued_bytes = in.peak_queued_bytes();
  c.cpu_seconds = in.cpu_seconds();
  c.slot_cpu_seconds = in.slot_cpu_seconds();
  c.copy_tests = in.copy_tests();
  return c;
}

void ToWire(Slot from, Slot to, const LinkTraffic& t, wire::LinkTraffic& out) {
  out.set_from(from);
  out.set_to(to);
  out.set_ray_packets(t.ray_packets);
  out.set_ray_bytes(t.ray_bytes);
  out.set_return_packets(t.return_packets);
  out.set_return_bytes(t.return_bytes);
}

LinkTraffic FromWire(const wire::LinkTraffic& in) {
  return {in.ray_packets(), in.ray_bytes(), in.return_packets(), in.return_bytes()};
}

}  // namespace treeray
