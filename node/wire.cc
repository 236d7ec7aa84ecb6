#include "node/wire.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace treeray {
namespace {

absl::Status Bad(const std::string& what) { return absl::InvalidArgumentError(what); }
void WriteRayGeometry(const RayPacket& p, wire::Ray& m, RecursionMode mode);
void WriteSearchState(const RayPacket& p, wire::Ray& m);
absl::StatusOr<RayPacket> ReadSearchState(const wire::Ray& m, const WireLimits& lim, RayPacket p);

bool Finite(std::initializer_list<double> xs) {
  for (double x : xs)
    if (!std::isfinite(x)) return false;
  return true;
}

}  // namespace

void ToWire(const RayPacket& p, wire::Ray& m, RecursionMode mode) {
  const RayWork& r = p.ray;
  m.set_type(static_cast<uint32_t>(r.type));
  m.set_pixel(r.pixel);
  m.set_sample(r.sample);
  if (r.type != RayType::kPrimary) {
    m.set_depth(r.depth);
    m.set_path(r.path);
    WriteRayGeometry(p, m, mode);
  }
  WriteSearchState(p, m);
}

namespace {

void WriteRayGeometry(const RayPacket& p, wire::Ray& m, RecursionMode mode) {
  const RayWork& r = p.ray;
  m.set_skip(r.skip == kNoElement ? 0 : r.skip + 1);
  if (r.skip != kNoElement) m.set_inward(r.inward);
  m.set_ox(r.origin.x);
  m.set_oy(r.origin.y);
  m.set_oz(r.origin.z);
  if (r.type == RayType::kShadow) {
    m.set_light(r.light);
    m.set_light_sample(r.light_sample);
  } else {
    m.set_dx(r.dir.x);
    m.set_dy(r.dir.y);
    m.set_dz(r.dir.z);
    if (r.tmin != 0) m.set_tmin(r.tmin);
    if (!std::isinf(r.tmax)) m.set_tmax(r.tmax);
  }
  if (mode == RecursionMode::kAccumulate || r.type != RayType::kShadow) {
    m.set_wr(r.weight.x);
    m.set_wg(r.weight.y);
    m.set_wb(r.weight.z);
  }
  if (mode == RecursionMode::kReturn) {
    m.set_fr(r.factor.x);
    m.set_fg(r.factor.y);
    m.set_fb(r.factor.z);
  }
}

void WriteSearchState(const RayPacket& p, wire::Ray& m) {
  m.set_shade(p.phase == RayPacket::Phase::kShade);
  if (p.best != kNoElement) {
    m.set_t_best(p.t_best);
    m.set_best(p.best + 1);
    m.set_best_slot(p.best_slot);
  }
  m.set_ret_slot(p.ret.slot);
  m.set_ret_wait(p.ret.wait_id);
  m.set_visits(p.visits);
  m.set_hops(p.hops);
}

}  // namespace

void ToWire(const ReturnPacket& p, wire::Return& m) {
  m.set_slot(p.to.slot);
  m.set_wait_id(p.to.wait_id);
  m.set_r(p.value.x);
  m.set_g(p.value.y);
  m.set_b(p.value.z);
  m.set_pixel(p.pixel);
}

absl::StatusOr<RayPacket> FromWire(const wire::Ray& m, const WireLimits& lim) {
  if (m.type() >= kRayTypeCount) return Bad(absl::StrCat("ray.type ", m.type(), " is not a ray type"));
  if (m.depth() > static_cast<uint32_t>(lim.max_depth) + 1) return Bad(absl::StrCat("ray.depth ", m.depth(), " beyond max_depth"));
  if (m.pixel() >= lim.pixel_count) return Bad(absl::StrCat("ray.pixel ", m.pixel(), " outside the image"));
  if (m.skip() > lim.element_count) return Bad(absl::StrCat("ray.skip ", m.skip() - 1, " is no element"));
  if (!Finite({m.ox(), m.oy(), m.oz(), m.dx(), m.dy(), m.dz(), m.tmin(), m.wr(), m.wg(), m.wb(), m.fr(), m.fg(),
               m.fb()}) ||
      (m.has_tmax() && !std::isfinite(m.tmax())) || (m.has_t_best() && !std::isfinite(m.t_best())))
    return Bad("ray: non-finite number");
  RayPacket p;
  RayWork& r = p.ray;
  r.type = static_cast<RayType>(m.type());
  if (r.type == RayType::kPrimary) {
    if (lim.camera == nullptr) return Bad("ray: a primary ray, but this node has no camera to rebuild it");
    if (m.sample() >= static_cast<uint32_t>(lim.spp))
      return Bad(absl::StrCat("ray.sample ", m.sample(), " of a primary ray is not below spp ", lim.spp));
    if (m.depth() != 0 || m.path() != 0 || m.skip() != 0 || m.ox() != 0 || m.oy() != 0 || m.oz() != 0 ||
        m.dx() != 0 || m.dy() != 0 || m.dz() != 0 || m.has_tmax() || m.tmin() != 0 || m.inward() ||
        m.wr() != 0 || m.wg() != 0 || m.wb() != 0 || m.fr() != 0 || m.fg() != 0 || m.fb() != 0 ||
        m.light() != 0 || m.light_sample() != 0)
      return Bad("ray: a primary ray carries only its pixel and sample");
    r = MakePrimaryRay(*lim.camera, lim.width, lim.seed, lim.spp, m.pixel(), m.sample());
    return ReadSearchState(m, lim, std::move(p));
  }
  r.depth = static_cast<uint8_t>(m.depth());
  r.pixel = m.pixel();
  r.sample = m.sample();
  r.path = m.path();
  r.skip = m.skip() == 0 ? kNoElement : m.skip() - 1;
  if (m.inward() && m.skip() == 0) return Bad("ray: inward without a surface it leaves");
  r.inward = m.inward();
  r.origin = Vec3(m.ox(), m.oy(), m.oz());
  if (r.type == RayType::kShadow) {
    if (lim.lights == nullptr) return Bad("ray: a shadow ray, but this node has no lights to aim it");
    if (m.dx() != 0 || m.dy() != 0 || m.dz() != 0 || m.has_tmax() || m.tmin() != 0)
      return Bad("ray: a shadow ray carries its light sample, not its direction");
    if (m.light() >= lim.lights->size()) return Bad(absl::StrCat("ray.light ", m.light(), " is no light"));
    const Light& light = (*lim.lights)[m.light()];
    const uint32_t samples = light.type == Light::Type::kQuad ? static_cast<uint32_t>(light.samples) : 1;
    if (m.light_sample() >= samples)
      return Bad(absl::StrCat("ray.light_sample ", m.light_sample(), " is not below light ", m.light(), "'s ",
                              samples, " samples"));
    r.light = m.light();
    r.light_sample = static_cast<uint16_t>(m.light_sample());
    AimShadowRay(r, *lim.lights, lim.seed);
  } else {
    if (m.light() != 0 || m.light_sample() != 0) return Bad("ray: only shadow rays aim at a light");
    r.dir = Vec3(m.dx(), m.dy(), m.dz());
    const double len = glm::length(r.dir);
    if (!(std::abs(len - 1) < 1e-6)) return Bad("ray: direction is not a unit vector");
    r.tmin = m.tmin();
    r.tmax = m.has_tmax() ? m.tmax() : kInfinity;
    if (!(r.tmin >= 0 && r.tmin <= r.tmax)) return Bad("ray: interval is not [tmin >= 0, tmax >= tmin]");
  }
  r.weight = Vec3(m.wr(), m.wg(), m.wb());
  r.factor = Vec3(m.fr(), m.fg(), m.fb());
  return ReadSearchState(m, lim, std::move(p));
}

namespace {

absl::StatusOr<RayPacket> ReadSearchState(const wire::Ray& m, const WireLimits& lim, RayPacket p) {
  p.phase = m.shade() ? RayPacket::Phase::kShade : RayPacket::Phase::kSearch;
  if (m.best() != 0) {
    if (m.best() > lim.element_count) return Bad(absl::StrCat("ray.best ", m.best() - 1, " is no element"));
    if (m.best_slot() < 1 || m.best_slot() > lim.slot_count)
      return Bad(absl::StrCat("ray.best_slot ", m.best_slot(), " is no slot"));
    if (!m.has_t_best()) return Bad("ray: best hit without t_best");
    p.best = m.best() - 1;
    p.best_slot = m.best_slot();
    p.t_best = m.t_best();
  } else if (m.shade()) {
    return Bad("ray: to be shaded but has no hit");
  }
  if (m.ret_slot() > lim.slot_count) return Bad(absl::StrCat("ray.ret_slot ", m.ret_slot(), " is no slot"));
  p.ret = {m.ret_slot(), m.ret_wait()};
  if (m.visits() > 0xFFFF || m.hops() > 0xFFFF) return Bad("ray: journey counters out of range");
  p.visits = static_cast<uint16_t>(m.visits());
  p.hops = static_cast<uint16_t>(m.hops());
  return p;
}

}  // namespace

absl::StatusOr<ReturnPacket> FromWire(const wire::Return& m, const WireLimits& lim) {
  if (m.slot() < 1 || m.slot() > lim.slot_count) return Bad(absl::StrCat("return.slot ", m.slot(), " is no slot"));
  if (m.pixel() >= lim.pixel_count) return Bad(absl::StrCat("return.pixel ", m.pixel(), " outside the image"));
  if (!Finite({m.r(), m.g(), m.b()})) return Bad("return: non-finite number");
  return ReturnPacket{{m.slot(), m.wait_id()}, Vec3(m.r(), m.g(), m.b()), m.pixel()};
}

absl::Status ValidateBatch(const wire::RayBatch& b, Slot self, const WireLimits& lim) {
  const std::string peer = absl::StrCat("batch from slot ", b.from_slot());
  if (b.from_slot() < 1 || b.from_slot() > lim.slot_count) return Bad(absl::StrCat(peer, ": unknown sender slot"));
  if (b.to_slot() != self) return Bad(absl::StrCat(peer, ": addressed to slot ", b.to_slot(), ", this is ", self));
  if (static_cast<size_t>(b.rays_size()) + b.returns_size() > lim.max_batch)
    return Bad(absl::StrCat(peer, ": ", b.rays_size() + b.returns_size(), " packets, more than ", lim.max_batch));
  for (int i = 0; i < b.rays_size(); ++i)
    if (auto p = FromWire(b.rays(i), lim); !p.ok())
      return Bad(absl::StrCat(peer, ": rays[", i, "]: ", p.status().message()));
  for (int i = 0; i < b.returns_size(); ++i) {
    auto p = FromWire(b.returns(i), lim);
    if (!p.ok()) return Bad(absl::StrCat(peer, ": returns[", i, "]: ", p.status().message()));
    if (p->to.slot != self) return Bad(absl::StrCat(peer, ": returns[", i, "] is for slot ", p->to.slot));
  }
  return absl::OkStatus();
}

}  // namespace treeray
