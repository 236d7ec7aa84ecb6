#include "cluster/ray_wire.h"

#include <bit>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "cluster/record_codec.h"
#include "common/status_macros.h"

// Record layout (little-endian; varint = protobuf base-128).
//
// Ray record:
//   u8 flags     bits 0-1 ray type, 2 shade phase, 3 has best hit, 4 has
//                skip, 5 inward, 6 has return address, 7 ext byte follows
//   [u8 ext]     bit 0 interval, 1 weight as doubles, 2 factor as doubles
//   varint pixel, varint sample
//   primary rays stop here (then the search state); others go on:
//   u8 depth, varint path, [varint skip], f64 x3 origin,
//   shadow: varint light, varint light_sample
//   others: f64 x3 direction, [f64 tmin, f64 tmax]
//   weight (accumulate, or radiance rays): f32 x3 (f64 x3 if ext bit 1)
//   factor (return mode): f32 x3 (f64 x3 if ext bit 2)
//   [f64 t_best, varint best, varint best_slot]
//   [varint ret_slot, varint ret_wait]
//   varint stops, varint slot x stops   the route still to come, next last
//
// Return record:
//   u8 flags     bit 0 value as doubles
//   varint wait_id, f32 x3 value (f64 x3), varint pixel
//   (its slot is the receiver's: a batch goes to one slot)

namespace treeray {
namespace {

enum RayFlag : uint8_t {
  kTypeMask = 0x3,
  kShade = 1 << 2,
  kHasBest = 1 << 3,
  kHasSkip = 1 << 4,
  kInward = 1 << 5,
  kHasRet = 1 << 6,
  kHasExt = 1 << 7,
};
enum ExtFlag : uint8_t {
  kInterval = 1 << 0,
  kWideWeight = 1 << 1,
  kWideFactor = 1 << 2,
  kExtKnown = 0x7
};
enum ReturnFlag : uint8_t { kWideValue = 1 << 0, kReturnKnown = 0x1 };

bool IsFloat(double x) { return static_cast<double>(static_cast<float>(x)) == x; }
bool IsFloat(const Vec3& v) { return IsFloat(v.x) && IsFloat(v.y) && IsFloat(v.z); }

absl::Status Bad(const std::string& what) { return absl::InvalidArgumentError(what); }
const absl::Status& Truncated() {
  static const absl::Status* st =
      new absl::Status(absl::InvalidArgumentError("record is truncated"));
  return *st;
}
bool Finite(const Vec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

namespace {

// A shadow ray's light and sample, and its aim at them.
absl::Status ReadShadowAim(RecordReader& in, const WireLimits& lim, uint8_t ext, RayWork& r) {
  if (ext & kInterval) return Bad("ray: a shadow ray carries its light sample, not its interval");
  uint32_t light = 0, light_sample = 0;
  if (!in.Varint32(light) || !in.Varint32(light_sample)) return Truncated();
  if (lim.lights == nullptr) return Bad("ray: a shadow ray, but this node has no lights to aim it");
  if (light >= lim.lights->size()) return Bad(absl::StrCat("ray.light ", light, " is no light"));
  const Light& l = (*lim.lights)[light];
  const uint32_t samples = l.type == Light::Type::kQuad ? static_cast<uint32_t>(l.samples) : 1;
  if (light_sample >= samples)
    return Bad(absl::StrCat("ray.light_sample ", light_sample, " is not below light ", light, "'s ",
                            samples, " samples"));
  r.light = light;
  r.light_sample = static_cast<uint16_t>(light_sample);
  AimShadowRay(r, *lim.lights, lim.seed);
  return absl::OkStatus();
}

// A reflected or refracted ray's direction and interval.
absl::Status ReadDirection(RecordReader& in, uint8_t ext, RayWork& r) {
  if (!in.Vec(r.dir, true)) return Truncated();
  if (!Finite(r.dir)) return Bad("ray: non-finite direction");
  if (!(std::abs(glm::length(r.dir) - 1) < 1e-6)) return Bad("ray: direction is not a unit vector");
  if (ext & kInterval) {
    if (!in.Raw(r.tmin) || !in.Raw(r.tmax)) return Truncated();
    if (!std::isfinite(r.tmin) || std::isnan(r.tmax)) return Bad("ray: non-finite interval");
  }
  if (!(r.tmin >= 0 && r.tmin <= r.tmax))
    return Bad("ray: interval is not [tmin >= 0, tmax >= tmin]");
  return absl::OkStatus();
}

// What a ray that is not a camera ray carries: depth, path, the surface
// it leaves, its origin, its aim, its weight and factor.
absl::Status ReadSecondary(RecordReader& in, const WireLimits& lim, uint8_t flags, uint8_t ext,
                           RayWork& r) {
  uint8_t depth = 0;
  if (!in.U8(depth) || !in.Varint(r.path)) return Truncated();
  if (depth > lim.max_depth + 1) return Bad(absl::StrCat("ray.depth ", depth, " beyond max_depth"));
  r.depth = depth;
  if (flags & kHasSkip) {
    uint32_t skip = 0;
    if (!in.Varint32(skip)) return Truncated();
    if (skip >= lim.element_count) return Bad(absl::StrCat("ray.skip ", skip, " is no element"));
    r.skip = skip;
  } else if (flags & kInward) {
    return Bad("ray: inward without a surface it leaves");
  }
  r.inward = (flags & kInward) != 0;
  if (!in.Vec(r.origin, true)) return Truncated();
  if (!Finite(r.origin)) return Bad("ray: non-finite origin");
  if (r.type == RayType::kShadow) {
    TR_RETURN_IF_ERROR(ReadShadowAim(in, lim, ext, r));
  } else {
    TR_RETURN_IF_ERROR(ReadDirection(in, ext, r));
  }
  r.weight = Vec3(0);
  r.factor = Vec3(0);
  if (lim.mode == RecursionMode::kAccumulate || r.type != RayType::kShadow) {
    if (!in.Vec(r.weight, ext & kWideWeight)) return Truncated();
    if (!Finite(r.weight)) return Bad("ray: non-finite weight");
  }
  if (lim.mode == RecursionMode::kReturn) {
    if (!in.Vec(r.factor, ext & kWideFactor)) return Truncated();
    if (!Finite(r.factor)) return Bad("ray: non-finite factor");
  }
  return absl::OkStatus();
}

// The search state: the best hit so far, where the ray returns to, and
// the stops of its route still to come.
absl::Status ReadSearchState(RecordReader& in, const WireLimits& lim, uint8_t flags, RayPacket& p) {
  if (flags & kHasBest) {
    uint32_t best = 0, best_slot = 0;
    if (!in.Raw(p.t_best) || !in.Varint32(best) || !in.Varint32(best_slot)) return Truncated();
    if (!std::isfinite(p.t_best)) return Bad("ray: non-finite t_best");
    if (best >= lim.element_count) return Bad(absl::StrCat("ray.best ", best, " is no element"));
    if (best_slot < 1 || best_slot > lim.slot_count)
      return Bad(absl::StrCat("ray.best_slot ", best_slot, " is no slot"));
    p.best = best;
    p.best_slot = best_slot;
  } else if (flags & kShade) {
    return Bad("ray: to be shaded but has no hit");
  }
  if (flags & kHasRet) {
    if (!in.Varint32(p.ret.slot) || !in.Varint(p.ret.wait_id)) return Truncated();
    if (p.ret.slot > lim.slot_count)
      return Bad(absl::StrCat("ray.ret_slot ", p.ret.slot, " is no slot"));
  }
  uint32_t stops = 0;
  if (!in.Varint32(stops)) return Truncated();
  if (stops > lim.slot_count)
    return Bad(absl::StrCat("ray.route: ", stops, " stops in a tree of ", lim.slot_count));
  if (stops > 0 && (flags & kShade)) return Bad("ray: to be shaded but still has stops to search");
  for (uint32_t i = 0; i < stops; ++i) {
    uint32_t k = 0;
    if (!in.Varint32(k)) return Truncated();
    if (k < 1 || k > lim.slot_count)
      return Bad(absl::StrCat("ray.route[", i, "]: ", k, " is no slot"));
    p.route.push_back(static_cast<uint16_t>(k));
  }
  return absl::OkStatus();
}

}  // namespace

// Decodes one ray record into `p`, a packet as default-constructed: in
// place in the batch's list, since a packet is some 200 bytes and every
// ray that crosses a link is decoded once.
absl::Status ReadRay(RecordReader& in, const WireLimits& lim, RayPacket& p) {
  uint8_t flags = 0, ext = 0;
  if (!in.U8(flags)) return Truncated();
  if ((flags & kHasExt) && !in.U8(ext)) return Truncated();
  if (ext & ~kExtKnown) return Bad(absl::StrCat("ray: unknown flags ", ext & ~kExtKnown));
  RayWork& r = p.ray;
  r.type = static_cast<RayType>(flags & kTypeMask);
  uint32_t pixel = 0, sample = 0;
  if (!in.Varint32(pixel) || !in.Varint32(sample)) return Truncated();
  if (pixel >= lim.pixel_count) return Bad(absl::StrCat("ray.pixel ", pixel, " outside the image"));
  if (r.type == RayType::kPrimary) {
    if (flags & (kHasSkip | kInward | kHasExt))
      return Bad("ray: a primary ray carries only its pixel and sample");
    if (lim.camera == nullptr)
      return Bad("ray: a primary ray, but this node has no camera to rebuild it");
    if (sample >= static_cast<uint32_t>(lim.spp))
      return Bad(
          absl::StrCat("ray.sample ", sample, " of a primary ray is not below spp ", lim.spp));
    r = MakePrimaryRay(*lim.camera, lim.width, lim.seed, lim.spp, pixel, sample);
  } else {
    r.pixel = pixel;
    r.sample = sample;
    TR_RETURN_IF_ERROR(ReadSecondary(in, lim, flags, ext, r));
  }
  p.phase = (flags & kShade) ? RayPacket::Phase::kShade : RayPacket::Phase::kSearch;
  return ReadSearchState(in, lim, flags, p);
}

absl::StatusOr<ReturnPacket> ReadReturn(RecordReader& in, Slot self, const WireLimits& lim) {
  uint8_t flags = 0;
  if (!in.U8(flags)) return Truncated();
  if (flags & ~kReturnKnown)
    return Bad(absl::StrCat("return: unknown flags ", flags & ~kReturnKnown));
  ReturnPacket p;
  p.to.slot = self;
  if (!in.Varint(p.to.wait_id) || !in.Vec(p.value, flags & kWideValue) || !in.Varint32(p.pixel))
    return Truncated();
  if (p.pixel >= lim.pixel_count)
    return Bad(absl::StrCat("return.pixel ", p.pixel, " outside the image"));
  if (!Finite(p.value)) return Bad("return: non-finite value");
  return p;
}

}  // namespace

BatchWriter::BatchWriter(Slot from, Slot to, RecursionMode mode)
    : from_(from), to_(to), mode_(mode) {}

size_t BatchWriter::Add(const RayPacket& p) {
  const size_t before = records_.size();
  const RayWork& r = p.ray;
  const bool primary = r.type == RayType::kPrimary;
  const bool shadow = r.type == RayType::kShadow;
  const bool has_ret = p.ret.slot != 0 || p.ret.wait_id != 0;
  const bool send_weight = !primary && (mode_ == RecursionMode::kAccumulate || !shadow);
  const bool send_factor = !primary && mode_ == RecursionMode::kReturn;
  uint8_t ext = 0;
  if (!primary && !shadow && (r.tmin != 0 || !std::isinf(r.tmax))) ext |= kInterval;
  if (send_weight && !IsFloat(r.weight)) ext |= kWideWeight;
  if (send_factor && !IsFloat(r.factor)) ext |= kWideFactor;
  uint8_t flags = static_cast<uint8_t>(r.type) & kTypeMask;
  if (p.phase == RayPacket::Phase::kShade) flags |= kShade;
  if (p.best != kNoElement) flags |= kHasBest;
  if (!primary && r.skip != kNoElement) flags |= kHasSkip | (r.inward ? kInward : 0);
  if (has_ret) flags |= kHasRet;
  if (ext != 0) flags |= kHasExt;
  records_.push_back(static_cast<char>(flags));
  if (ext != 0) records_.push_back(static_cast<char>(ext));
  PutVarint(records_, r.pixel);
  PutVarint(records_, r.sample);
  if (!primary) {
    records_.push_back(static_cast<char>(r.depth));
    PutVarint(records_, r.path);
    if (r.skip != kNoElement) PutVarint(records_, r.skip);
    PutVec3(records_, r.origin, true);
    if (shadow) {
      PutVarint(records_, r.light);
      PutVarint(records_, r.light_sample);
    } else {
      PutVec3(records_, r.dir, true);
      if (ext & kInterval) {
        PutRaw(records_, r.tmin);
        PutRaw(records_, r.tmax);
      }
    }
    if (send_weight) PutVec3(records_, r.weight, ext & kWideWeight);
    if (send_factor) PutVec3(records_, r.factor, ext & kWideFactor);
  }
  if (p.best != kNoElement) {
    PutRaw(records_, p.t_best);
    PutVarint(records_, p.best);
    PutVarint(records_, p.best_slot);
  }
  if (has_ret) {
    PutVarint(records_, p.ret.slot);
    PutVarint(records_, p.ret.wait_id);
  }
  PutVarint(records_, p.route.size());
  for (size_t i = 0; i < p.route.size(); ++i) PutVarint(records_, p.route[i]);
  ++rays_;
  return records_.size() - before;
}

size_t BatchWriter::Add(const ReturnPacket& p) {
  const size_t before = return_records_.size();
  const bool wide = !IsFloat(p.value);
  return_records_.push_back(static_cast<char>(wide ? kWideValue : 0));
  PutVarint(return_records_, p.to.wait_id);
  PutVec3(return_records_, p.value, wide);
  PutVarint(return_records_, p.pixel);
  ++returns_;
  return return_records_.size() - before;
}

wire::RayBatch BatchWriter::Take() {
  wire::RayBatch b;
  b.set_from_slot(from_);
  b.set_to_slot(to_);
  b.set_ray_count(rays_);
  b.set_return_count(returns_);
  records_ += return_records_;  // ray records first, then returns
  b.set_records(std::move(records_));
  records_.clear();
  return_records_.clear();
  rays_ = returns_ = 0;
  return b;
}

absl::StatusOr<DecodedBatch> DecodeBatch(const wire::RayBatch& b, Slot self,
                                         const WireLimits& lim) {
  // Named only when a check fails: a batch is decoded every few hundred rays.
  auto peer = [&b] { return absl::StrCat("batch from slot ", b.from_slot()); };
  if (b.from_slot() < 1 || b.from_slot() > lim.slot_count)
    return Bad(absl::StrCat(peer(), ": unknown sender slot"));
  if (b.to_slot() != self)
    return Bad(absl::StrCat(peer(), ": addressed to slot ", b.to_slot(), ", this is ", self));
  const uint64_t packets = static_cast<uint64_t>(b.ray_count()) + b.return_count();
  if (packets > lim.max_batch)
    return Bad(absl::StrCat(peer(), ": ", packets, " packets, more than ", lim.max_batch));
  // Every record takes at least 3 bytes: a count beyond that is a lie.
  if (packets * 3 > b.records().size())
    return Bad(absl::StrCat(peer(), ": ", packets, " packets in ", b.records().size(), " bytes"));
  DecodedBatch out;
  out.from = b.from_slot();
  out.rays.reserve(b.ray_count());
  out.returns.reserve(b.return_count());
  RecordReader in(b.records());
  for (uint32_t i = 0; i < b.ray_count(); ++i) {
    // Each packet is made as its record is read: a batch that fails early
    // touches no more than it read.
    if (absl::Status st = ReadRay(in, lim, out.rays.emplace_back()); !st.ok())
      return Bad(absl::StrCat(peer(), ": rays[", i, "]: ", st.message()));
  }
  for (uint32_t i = 0; i < b.return_count(); ++i) {
    auto p = ReadReturn(in, self, lim);
    if (!p.ok()) return Bad(absl::StrCat(peer(), ": returns[", i, "]: ", p.status().message()));
    out.returns.push_back(*p);
  }
  if (!in.done()) return Bad(absl::StrCat(peer(), ": bytes left after the last record"));
  return out;
}

}  // namespace treeray
