#include "node/ray_protocol.h"

#include <algorithm>
#include <atomic>
#include <deque>

#include "absl/strings/str_cat.h"

namespace treeray {

// A ray being shaded in return mode on this thread, with the totals of
// its children that came back on the same stack.
struct RayProtocol::OpenFrame {
  RayProtocol* node = nullptr;
  uint64_t id = 0;
  Waiting w;
  bool parked = false;
};

thread_local std::vector<RayProtocol::OpenFrame*> RayProtocol::open_frames_;

RayProtocol::RayProtocol(Slot slot, std::shared_ptr<const SlotGeometry> geometry,
                         const RoutingTable* routing, ShadingContext shading, RecursionMode mode,
                         std::shared_ptr<const SlotCopies> copies)
    : slot_(slot),
      geometry_(std::move(geometry)),
      copies_(std::move(copies)),
      routing_(routing),
      shading_(shading),
      mode_(mode) {}

size_t RayProtocol::waiting() const {
  size_t n = 0;
  for (int i = 0; i < kShards; ++i) {
    absl::MutexLock lock(&shards_[i].mu);
    n += shards_[i].waiting.size();
  }
  return n;
}

void RayProtocol::DropCopiedStops(RayPacket& p, SlotCounters& c) const {
  // The nearest hit is the least in (t, id) order over every element the
  // route's slots hold, whatever order they are tested in, and a stop is
  // skipped only when its box lies beyond the best hit: testing the copies
  // now, out of route order, gives the same hit, so the same image.
  Route rest;
  for (size_t i = 0; i < p.route.size(); ++i)
    if (!copies_->covers(p.route[i])) rest.push_back(p.route[i]);
  p.route = std::move(rest);
  ++c.copy_tests;
}

void RayProtocol::Record(RayPacket& p, const Hit& h) const {
  if (!h.valid()) return;
  p.t_best = h.t;
  p.best = h.element;
  p.best_entry = h.entry;
  p.best_slot = slot_;  // shaded here (from a copy, when the copies found it)
}

absl::StatusOr<Element> RayProtocol::ElementAt(const RayPacket& p) const {
  // The hit's entry, when it is still where the search left it, saves a
  // search by id in each store (some twenty cache misses in a large one).
  const Hit h{p.t_best, p.best, p.best_entry};
  if (!copies_) return geometry_->element(h);
  if (geometry_->Holds(h)) return geometry_->elements().Get(h.entry);
  if (copies_->geometry().Holds(h)) return copies_->geometry().elements().Get(h.entry);
  if (const std::optional<size_t> entry = geometry_->EntryOf(h.element))
    return geometry_->elements().Get(*entry);
  return copies_->geometry().element(h.element);  // its error names the id
}

RayProtocol::Step RayProtocol::Advance(RayPacket& p, Outbox& out, SlotCounters& c) {
  if (copies_) {
    for (size_t i = 0; i < p.route.size(); ++i)
      if (copies_->covers(p.route[i])) return Step::kCopies;
  }
  const RayWork& r = p.ray;
  // The route was planned for [tmin, tmax]; only a hit shortens it.
  const bool shortened = r.type != RayType::kShadow && p.best != kNoElement && p.t_best < r.tmax;
  while (!p.route.empty()) {
    const Slot next = p.route.back();
    p.route.pop_back();
    if (shortened && !routing_->Meets(next, r.origin, r.dir, r.tmin, p.t_best)) continue;
    if (next == slot_) return Step::kHere;  // no packet needed
    Forward(next, std::move(p), out, c);
    return Step::kGone;
  }
  // The route is done: the hit (if any) is final.
  if (r.type == RayType::kShadow) {
    Finish(p, r.factor, out, c);  // nothing blocked it
    return Step::kGone;
  }
  if (p.best == kNoElement) {
    ++c.trace.misses;
    Finish(p, shading_.settings.background, out, c);
    return Step::kGone;
  }
  p.phase = RayPacket::Phase::kShade;
  if (p.best_slot == slot_) {
    Shade(std::move(p), out, c);
    return Step::kGone;
  }
  const Slot to = p.best_slot;
  Forward(to, std::move(p), out, c);
  return Step::kGone;
}

void RayProtocol::SendOn(RayPacket p, Outbox& out, SlotCounters& c) {
  for (;;) {
    switch (Advance(p, out, c)) {
      case Step::kGone:
        return;
      case Step::kCopies: {
        DropCopiedStops(p, c);
        const SlotIntersector& x = copies_->geometry().intersector();
        if (p.ray.type == RayType::kShadow) {
          if (x.Occluded(SegmentOf(p.ray))) {
            ++c.trace.shadow_blocked;
            Finish(p, Vec3(0), out, c, /*blocked=*/true);
            return;
          }
        } else {
          Record(p, x.Nearest(SegmentOf(p.ray), p.t_best, p.best));
        }
        break;
      }
      case Step::kHere:
        HandleRay(std::move(p), out, c);
        return;
    }
  }
}

namespace {

// The nearest hits of n rays (each beating its best so far) and whether n
// shadow rays are blocked: in one Embree packet when `packet`, else a ray
// at a time; the answers are the same.
void NearestOf(const SlotIntersector& x, const RaySegment* seg, size_t n, const double* best_t,
               const ElementId* best, Hit* hit, bool packet) {
  if (packet) {
    x.NearestPacket(seg, n, best_t, best, hit, /*coherent=*/true);
    return;
  }
  for (size_t k = 0; k < n; ++k) hit[k] = x.Nearest(seg[k], best_t[k], best[k]);
}

void OccludedOf(const SlotIntersector& x, const RaySegment* seg, size_t n, bool* blocked,
                bool packet) {
  if (packet) {
    x.OccludedPacket(seg, n, blocked);
    return;
  }
  for (size_t k = 0; k < n; ++k) blocked[k] = x.Occluded(seg[k]);
}

}  // namespace

void RayProtocol::TestInPackets(const SlotIntersector& x, std::vector<RayPacket>& rays,
                                std::vector<uint32_t>& at, bool coherent, Outbox& out,
                                SlotCounters& c) {
  constexpr size_t kPacket = SlotIntersector::kPacket;
  thread_local std::vector<uint32_t> radiance, shadow;
  radiance.clear();
  shadow.clear();
  for (uint32_t i : at) (rays[i].ray.type == RayType::kShadow ? shadow : radiance).push_back(i);
  RaySegment seg[kPacket];
  for (size_t b = 0; b < radiance.size(); b += kPacket) {
    const size_t n = std::min(kPacket, radiance.size() - b);
    double best_t[kPacket];
    ElementId best[kPacket];
    Hit hit[kPacket];
    for (size_t k = 0; k < n; ++k) {
      const RayPacket& p = rays[radiance[b + k]];
      seg[k] = SegmentOf(p.ray);
      best_t[k] = p.t_best;
      best[k] = p.best;
    }
    NearestOf(x, seg, n, best_t, best, hit, coherent);
    for (size_t k = 0; k < n; ++k) Record(rays[radiance[b + k]], hit[k]);
  }
  at.assign(radiance.begin(), radiance.end());
  for (size_t b = 0; b < shadow.size(); b += kPacket) {
    const size_t n = std::min(kPacket, shadow.size() - b);
    bool blocked[kPacket];
    for (size_t k = 0; k < n; ++k) seg[k] = SegmentOf(rays[shadow[b + k]].ray);
    OccludedOf(x, seg, n, blocked, coherent);
    for (size_t k = 0; k < n; ++k) {
      RayPacket& p = rays[shadow[b + k]];
      if (blocked[k]) {
        ++c.trace.shadow_blocked;
        Finish(p, Vec3(0), out, c, /*blocked=*/true);
      } else {
        at.push_back(shadow[b + k]);
      }
    }
  }
}

void RayProtocol::RunWave(std::vector<RayPacket>& rays, std::vector<Step>& steps, bool coherent,
                          Outbox& out, SlotCounters& c) {
  // Not entered again while it runs: what a ray shaded here spawns starts
  // one ray at a time (StartRay), so the scratch lists are this call's.
  thread_local std::vector<uint32_t> copies, here, live;
  live.clear();
  for (uint32_t i = 0; i < rays.size(); ++i)
    if (steps[i] != Step::kGone) live.push_back(i);
  while (!live.empty()) {
    copies.clear();
    here.clear();
    for (uint32_t i : live) (steps[i] == Step::kCopies ? copies : here).push_back(i);
    if (!copies.empty()) {
      for (uint32_t i : copies) DropCopiedStops(rays[i], c);
      TestInPackets(copies_->geometry().intersector(), rays, copies, coherent, out, c);
    }
    if (!here.empty()) {
      c.visits += here.size();
      TestInPackets(geometry_->intersector(), rays, here, coherent, out, c);
    }
    live.clear();
    for (const std::vector<uint32_t>* tested : {&copies, &here}) {
      for (uint32_t i : *tested) {
        steps[i] = Advance(rays[i], out, c);
        if (steps[i] != Step::kGone) live.push_back(i);
      }
    }
  }
  rays.clear();
}

void RayProtocol::StartRays(std::vector<RayPacket>& rays, bool coherent, Outbox& out,
                            SlotCounters& c) {
  thread_local std::vector<Step> steps;
  steps.resize(rays.size());
  for (size_t i = 0; i < rays.size(); ++i) {
    Begin(rays[i], c);
    steps[i] = Advance(rays[i], out, c);
  }
  RunWave(rays, steps, coherent, out, c);
}

void RayProtocol::StartRay(RayPacket p, Outbox& out, SlotCounters& c) {
  Begin(p, c);
  SendOn(std::move(p), out, c);
}

void RayProtocol::Begin(RayPacket& p, SlotCounters& c) const {
  ++c.trace.rays[static_cast<int>(p.ray.type)];
  p.phase = RayPacket::Phase::kSearch;
  p.t_best = kInfinity;
  p.best = kNoElement;
  p.best_entry = Hit::kNoEntry;
  p.best_slot = 0;
  if (routing_->slot_count() == 1) {
    // One slot: its C box is the scene's hull, which Embree's root test
    // culls as fast as a route would.
    p.route.assign(1, slot_);
  } else if (routing_->Plan(p.ray.origin, p.ray.dir, p.ray.tmin, p.ray.tmax, p.route, slot_) !=
             kRootSlot) {
    ++c.private_starts;
  }
}

void RayProtocol::HandleRay(RayPacket p, Outbox& out, SlotCounters& c) {
  if (p.phase == RayPacket::Phase::kShade) {
    Shade(std::move(p), out, c);
    return;
  }
  ++c.visits;
  const RayWork& r = p.ray;
  const SlotIntersector& x = geometry_->intersector();
  if (r.type == RayType::kShadow) {
    if (x.Occluded(SegmentOf(r))) {
      ++c.trace.shadow_blocked;
      Finish(p, Vec3(0), out, c, /*blocked=*/true);
      return;
    }
  } else {
    // Only a hit that beats the packet's best in (t, id) order comes back.
    const Hit h = x.Nearest(SegmentOf(r), p.t_best, p.best);
    Record(p, h);
  }
  SendOn(std::move(p), out, c);
}

bool RayProtocol::TracesRuns() const {
  return routing_->slot_count() == 1 || (copies_ && copies_->covers_all());
}

void RayProtocol::TraceRun(std::vector<RayWork>& wave, Outbox& out, SlotCounters& c) {
  constexpr size_t kPacket = SlotIntersector::kPacket;
  constexpr uint32_t kPixel = ~0u;  // a primary's total is its pixel's sample
  const bool returns = mode_ == RecursionMode::kReturn;
  const bool on_copies = routing_->slot_count() > 1;  // TracesRuns: the whole scene's
  const SlotGeometry& scene = on_copies ? copies_->geometry() : *geometry_;
  const SlotIntersector& x = scene.intersector();
  // Return mode: a ray that spawned waits as a record for its children's
  // totals; parents are made before their children, so a pass over the
  // records from the last to the first sends each total up once all its
  // children's are in. The sums are exact, so it is the total the
  // depth-first recursion gives.
  struct Open {
    ExactSum total;
    Vec3 factor;
    uint32_t parent;  // a record's index, or kPixel
    uint32_t pixel;
  };
  thread_local std::vector<Open> open;
  thread_local std::vector<RayWork> next;
  thread_local std::vector<uint32_t> radiance, shadow;     // indexes into the wave
  thread_local std::vector<uint32_t> parent, next_parent;  // per ray of the wave (return mode)
  open.clear();
  parent.assign(returns ? wave.size() : 0, kPixel);
  // A finished ray's value, as Finish and SendBack pass it on.
  auto finish = [&](uint32_t up, uint32_t pixel, const Vec3& value) {
    if (up == kPixel) {
      out.AddToPixel({pixel, value});
      return;
    }
    ++c.returns;
    open[up].total.Add(value);
  };
  // Packets pay for coherent rays: the first wave (camera rays through
  // neighbouring pixels) and the shadow rays of their hits, which leave
  // neighbouring points for the same light samples. Deeper waves scatter,
  // and Embree's single-ray traversal tests fewer boxes and elements for
  // them (200k spheres: 0.66 against 0.72 us of CPU a ray with every wave
  // in packets; the same answers either way).
  int wave_no = 0;
  while (!wave.empty()) {
    next.clear();
    next_parent.clear();
    radiance.clear();
    shadow.clear();
    for (uint32_t i = 0; i < wave.size(); ++i) {
      ++c.trace.rays[static_cast<int>(wave[i].type)];
      (wave[i].type == RayType::kShadow ? shadow : radiance).push_back(i);
    }
    (on_copies ? c.copy_tests : c.visits) += wave.size();
    RaySegment seg[kPacket];
    for (size_t b = 0; b < radiance.size(); b += kPacket) {
      const size_t n = std::min(kPacket, radiance.size() - b);
      double best_t[kPacket];
      ElementId best[kPacket];
      Hit hit[kPacket];
      for (size_t k = 0; k < n; ++k) {
        seg[k] = SegmentOf(wave[radiance[b + k]]);
        best_t[k] = kInfinity;
        best[k] = kNoElement;
      }
      NearestOf(x, seg, n, best_t, best, hit, /*packet=*/wave_no == 0);
      for (size_t k = 0; k < n; ++k) {
        const uint32_t i = radiance[b + k];
        const RayWork& r = wave[i];
        const bool primary = r.type == RayType::kPrimary;
        if (!hit[k].valid()) {
          ++c.trace.misses;
          const Vec3& bg = shading_.settings.background;
          if (returns) {
            finish(parent[i], r.pixel, primary ? bg : r.factor * bg);
          } else {
            out.AddToPixel({r.pixel, r.weight * bg});
          }
          continue;
        }
        ++c.trace.hits;
        const absl::StatusOr<Element> e = scene.element(hit[k]);
        if (!e.ok()) {
          out.Fail(absl::Status(e.status().code(), absl::StrCat("slot ", slot_, ": shading a ray: ",
                                                                e.status().message())));
          return;
        }
        // What the hit spawns goes straight into the next wave.
        const size_t before = next.size();
        const Vec3 local = treeray::Shade(shading_, r, *e, hit[k].element, hit[k].t, next);
        const size_t spawned = next.size() - before;
        if (!returns) {
          out.AddToPixel({r.pixel, r.weight * local});
        } else if (spawned == 0) {
          finish(parent[i], r.pixel, primary ? local : r.factor * local);
        } else {
          Open& o = open.emplace_back();
          o.total.Add(local);
          o.factor = primary ? Vec3(1) : r.factor;
          o.parent = parent[i];
          o.pixel = r.pixel;
          next_parent.insert(next_parent.end(), spawned, static_cast<uint32_t>(open.size() - 1));
        }
      }
    }
    for (size_t b = 0; b < shadow.size(); b += kPacket) {
      const size_t n = std::min(kPacket, shadow.size() - b);
      bool blocked[kPacket];
      for (size_t k = 0; k < n; ++k) seg[k] = SegmentOf(wave[shadow[b + k]]);
      OccludedOf(x, seg, n, blocked, /*packet=*/wave_no <= 1);
      for (size_t k = 0; k < n; ++k) {
        const uint32_t i = shadow[b + k];
        const RayWork& r = wave[i];
        if (blocked[k]) ++c.trace.shadow_blocked;
        if (returns) {
          finish(parent[i], r.pixel, blocked[k] ? Vec3(0) : r.factor);
        } else if (!blocked[k]) {
          out.AddToPixel({r.pixel, r.weight});
        }
      }
    }
    wave.swap(next);
    parent.swap(next_parent);
    ++wave_no;
  }
  for (size_t i = open.size(); i-- > 0;) {
    const Open& o = open[i];
    finish(o.parent, o.pixel, o.factor * o.total.Value());
  }
}

void RayProtocol::Shade(RayPacket p, Outbox& out, SlotCounters& c) {
  ++c.trace.hits;
  // Children are started before this frame returns, so each depth of the
  // (local, depth-first) recursion needs its own list; a deque keeps the
  // outer frames' lists in place while inner frames add theirs.
  thread_local std::deque<std::vector<RayWork>> scratch;
  thread_local size_t depth = 0;
  if (scratch.size() <= depth) scratch.resize(depth + 1);
  std::vector<RayWork>& spawned = scratch[depth];
  spawned.clear();
  struct DepthGuard {
    size_t& d;
    explicit DepthGuard(size_t& x) : d(++x) {}
    ~DepthGuard() { --d; }
  } guard(depth);
  const absl::StatusOr<Element> hit = ElementAt(p);
  if (!hit.ok()) {
    out.Fail(absl::Status(hit.status().code(), absl::StrCat("slot ", slot_, ": shading a ray: ",
                                                            hit.status().message())));
    return;
  }
  const Vec3 local = treeray::Shade(shading_, p.ray, *hit, p.best, p.t_best, spawned);
  if (mode_ == RecursionMode::kAccumulate) {
    out.AddToPixel({p.ray.pixel, p.ray.weight * local});
    for (RayWork& child : spawned) {
      RayPacket cp;
      cp.ray = child;
      StartRay(std::move(cp), out, c);
    }
    return;
  }
  if (spawned.empty()) {
    Finish(p, local, out, c);
    return;
  }
  // Return mode. The ray waits for its children's totals; while they are
  // traced on this thread's stack their totals are summed here, and the
  // ray is parked in the shared table only once one of them (or of their
  // descendants) leaves for a peer, whose answer may come on any thread.
  OpenFrame f;
  f.node = this;
  f.id = next_id_.fetch_add(1, std::memory_order_relaxed);
  f.w.total.Add(local);
  f.w.factor = p.ray.type == RayType::kPrimary ? Vec3(1) : p.ray.factor;
  f.w.remaining = static_cast<uint32_t>(spawned.size());
  f.w.pixel = p.ray.pixel;
  f.w.ret = p.ret;
  open_frames_.push_back(&f);
  for (RayWork& child : spawned) {
    RayPacket cp;
    cp.ray = child;
    cp.ret = {slot_, f.id};
    StartRay(std::move(cp), out, c);
  }
  open_frames_.pop_back();
  if (!f.parked) SendBack(ReturnPacket{f.w.ret, f.w.factor * f.w.total.Value(), f.w.pixel}, out, c);
}

void RayProtocol::Park(OpenFrame& f, SlotCounters& c) {
  Shard& shard = shards_[f.id % kShards];
  absl::MutexLock lock(&shard.mu);
  shard.waiting[f.id] = f.w;
  f.parked = true;
  c.peak_waiting = std::max<uint64_t>(c.peak_waiting, waiting_count_.fetch_add(1) + 1);
}

void RayProtocol::Forward(Slot to, RayPacket p, Outbox& out, SlotCounters& c) {
  for (OpenFrame* f : open_frames_)
    if (!f->parked) f->node->Park(*f, c);
  ++c.forwards;
  out.SendRay(slot_, to, std::move(p));
}

void RayProtocol::Finish(const RayPacket& p, const Vec3& value, Outbox& out, SlotCounters& c,
                         bool blocked) {
  const RayWork& r = p.ray;
  if (mode_ == RecursionMode::kAccumulate) {
    if (r.type == RayType::kShadow) {
      // Only the weight: accumulate-mode packets carry no factor.
      if (!blocked) out.AddToPixel({r.pixel, r.weight});
    } else {
      out.AddToPixel({r.pixel, r.weight * value});
    }
    return;
  }
  // Return mode: the ray's total, weighted by its own factor, goes back to
  // the ray that spawned it (or to the pixel, for a primary).
  const Vec3 returned =
      r.type == RayType::kShadow || r.type == RayType::kPrimary ? value : r.factor * value;
  SendBack(ReturnPacket{p.ret, returned, r.pixel}, out, c);
}

void RayProtocol::SendBack(ReturnPacket rp, Outbox& out, SlotCounters& c) {
  if (rp.to.slot == 0) {  // a primary's total is its pixel sample
    out.AddToPixel({rp.pixel, rp.value});
    return;
  }
  ++c.returns;
  if (rp.to.slot == slot_) {
    for (auto it = open_frames_.rbegin(); it != open_frames_.rend(); ++it) {
      OpenFrame& f = **it;
      if (f.node != this || f.id != rp.to.wait_id || f.parked) continue;
      f.w.total.Add(rp.value);  // finished by Shade once its children are all out
      --f.w.remaining;
      return;
    }
    HandleReturn(rp, out, c);
    return;
  }
  out.SendReturn(slot_, rp.to.slot, rp);
}

void RayProtocol::HandleReturn(const ReturnPacket& rp, Outbox& out, SlotCounters& c) {
  Waiting done;
  {
    Shard& shard = shards_[rp.to.wait_id % kShards];
    absl::MutexLock lock(&shard.mu);
    auto it = shard.waiting.find(rp.to.wait_id);
    if (it == shard.waiting.end()) {
      // Nothing here waits for it: dropping it would leave a pixel
      // silently short, so the frame fails instead.
      out.Fail(absl::InternalError(absl::StrCat("slot ", slot_, ": a return packet for pixel ",
                                                rp.pixel, " names wait id ", rp.to.wait_id,
                                                ", which no ray here awaits")));
      return;
    }
    it->second.total.Add(rp.value);
    if (--it->second.remaining > 0) return;
    done = it->second;
    shard.waiting.erase(it);
    waiting_count_.fetch_sub(1);
  }
  SendBack(ReturnPacket{done.ret, done.factor * done.total.Value(), done.pixel}, out, c);
}

}  // namespace treeray
