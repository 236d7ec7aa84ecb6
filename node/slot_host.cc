#include "node/slot_host.h"

#include <malloc.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "cluster/film_tile_pool.h"
#include "cluster/scene_wire.h"
#include "common/log_line.h"
#include "common/thread_pool.h"

namespace treeray {

uint64_t PhysicalMemoryBytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGESIZE);
  return pages > 0 && size > 0 ? static_cast<uint64_t>(pages) * static_cast<uint64_t>(size) : 0;
}

SlotHost::SlotHost(NodeOptions options)
    : options_(std::move(options)),
      threads_(options_.threads > 0 ? options_.threads : DefaultThreadCount()) {
  {
    absl::MutexLock lock(&mu_);
    device_ = options_.device;
  }
  workers_.reserve(threads_);
  for (int w = 0; w < threads_; ++w) workers_.emplace_back([this, w] { WorkerLoop(w); });
}

SlotHost::~SlotHost() { Stop(); }

void SlotHost::Stop() {
  std::shared_ptr<FrameTracer> f;
  {
    absl::MutexLock lock(&mu_);
    if (stopping_) return;
    stopping_ = true;
    f = frame_;
  }
  if (f) CloseFrame(f);
  for (std::thread& t : workers_) t.join();
  workers_.clear();
}

void SlotHost::WorkerLoop(int worker) {
  // Every worker joins every frame ever started, even one closed before
  // it woke: CloseFrame counts on each of them leaving it.
  uint64_t seen = 0;
  for (;;) {
    std::shared_ptr<FrameTracer> f;
    {
      absl::MutexLock lock(&mu_);
      auto ready = [this, &seen]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
        return stopping_ || frame_generation_ != seen;
      };
      mu_.Await(absl::Condition(&ready));
      if (frame_generation_ == seen) return;  // stopping, nothing new to leave
      seen = frame_generation_;
      f = latest_;
    }
    if (f) f->Work(worker, rays_handled_);
  }
}

absl::Status SlotHost::Configure(const wire::NodeConfig& config) {
  const wire::NodeConfig* in = &config;
  if (start_resident_bytes_.load() == 0) {
    // Film tiles that earlier frames in this process left are no part of
    // the idle node that --memory is counted over (sparse ones were
    // malloc's, so its free pages go back too).
    FilmTilePool::Trim();
    malloc_trim(0);
    start_resident_bytes_.store(ReadProcessMemory().resident_bytes);
  }
  auto cfg = std::make_shared<Config>();
  if (in->slot_count() < 1 || in->slot() < 1 || in->slot() > in->slot_count())
    return absl::InvalidArgumentError(absl::StrCat("configure: slot ", in->slot(), " of ",
                                                   in->slot_count(), " is not a slot of the tree"));
  if (in->slot_count() > 65535)
    return absl::InvalidArgumentError(
        absl::StrCat("configure: ", in->slot_count(), " slots; a route names slots in 16 bits"));
  if (static_cast<uint32_t>(in->peers_size()) != in->slot_count())
    return absl::InvalidArgumentError("configure: one peer address per slot is needed");
  if (in->materials_size() < 1) return absl::InvalidArgumentError("configure: no materials");
  cfg->slot = in->slot();
  cfg->slot_count = in->slot_count();
  cfg->capacity = in->capacity();
  cfg->peers.assign(in->peers().begin(), in->peers().end());
  for (int i = 0; i < in->materials_size(); ++i) {
    auto m = FromWire(in->materials(i), i);
    if (!m.ok()) return m.status();
    cfg->materials.push_back(*m);
  }
  for (int i = 0; i < in->lights_size(); ++i) {
    auto l = FromWire(in->lights(i), i);
    if (!l.ok()) return l.status();
    cfg->lights.push_back(*l);
  }
  cfg->texture_count = in->texture_count();
  for (size_t i = 0; i < cfg->materials.size(); ++i)
    for (uint32_t t : {cfg->materials[i].base_map, cfg->materials[i].emission_map})
      if (t != kNoTexture && t >= cfg->texture_count)
        return absl::InvalidArgumentError(absl::StrCat("configure: materials[", i, "]: texture ", t,
                                                       " out of range (", cfg->texture_count,
                                                       " textures)"));
  cfg->element_count = in->element_count();
  cfg->scene_version = in->scene_version();
  if (!std::isfinite(in->ray_reach()) || in->ray_reach() < 0)
    return absl::InvalidArgumentError(
        absl::StrCat("configure: ray_reach ", in->ray_reach(), " is not finite and >= 0"));
  cfg->ray_reach = in->ray_reach();
  cfg->edit_key = in->edit_key();
  if (LeftSlot(cfg->slot) <= cfg->slot_count) {
    if (!in->has_split())
      return absl::InvalidArgumentError(
          absl::StrCat("configure: slot ", cfg->slot, " has children and no split to place by"));
    cfg->split = {in->split().left_below(), in->split().right_above()};
    if (absl::Status st = CheckSplit(cfg->split); !st.ok())
      return absl::InvalidArgumentError(
          absl::StrCat("configure: slot ", cfg->slot, ": ", st.message()));
  }
  std::shared_ptr<FrameTracer> old, last;
  {
    absl::MutexLock lock(&mu_);
    old = std::move(frame_);
  }
  if (old) CloseFrame(old);
  std::unique_ptr<SlotState> old_state;
  std::shared_ptr<const SlotGeometry> old_geometry;
  std::shared_ptr<const SlotCopies> old_copies;
  {
    absl::MutexLock lock(&mu_);
    config_ = cfg;
    config_slot_.store(cfg->slot);
    placement_taken_ = false;
    old_state = std::exchange(state_, std::make_unique<SlotState>(cfg->slot, cfg->slot_count));
    old_geometry = std::move(geometry_);
    old_copies = std::move(copies_);
    // Every frame started is closed by now, and every worker has left it
    // (FrameTracer::Close waits for them): the last one, with its
    // geometry and sums, need not outlive the tree it traced.
    last = std::move(latest_);
    peers_.clear();
    peers_.resize(cfg->slot_count + 1);
  }
  // The tree before goes before the next one arrives, and its memory back
  // to the system: glibc keeps what a thread's arena freed, and the next
  // placement's handler may allocate from another (a node placed again,
  // after an edit it had no room for, would hold both).
  const bool held = old_geometry != nullptr;
  old.reset();
  last.reset();
  old_state.reset();
  old_geometry.reset();
  old_copies.reset();
  textures_.Configure(cfg->scene_version, cfg->texture_count);
  if (held) malloc_trim(0);
  if (options_.log)
    LogF("treeray-node", "slot %u of %u configured (scene version %llu)\n", cfg->slot,
         cfg->slot_count, static_cast<unsigned long long>(cfg->scene_version));
  return absl::OkStatus();
}

absl::Status SlotHost::StartFrame(const wire::FrameSetup& setup_msg) {
  const wire::FrameSetup* setup = &setup_msg;
  std::shared_ptr<const Config> cfg;
  std::shared_ptr<const SlotGeometry> geometry;
  std::shared_ptr<const SlotCopies> copies;
  std::shared_ptr<FrameTracer> old;
  {
    absl::MutexLock lock(&mu_);
    cfg = config_;
    geometry = geometry_;
    copies = copies_;
    old = std::move(frame_);
  }
  // Copies of another layout revision (an edit since, a placement the
  // copies did not follow) may differ from their sources: not tested.
  if (copies && (setup->copies_revision() == 0 || copies->revision() != setup->copies_revision()))
    copies.reset();
  if (old) CloseFrame(old);
  if (!cfg || !geometry) return absl::FailedPreconditionError("start frame: node holds no scene");
  const std::string where = absl::StrCat("slot ", cfg->slot, ": start frame: ");
  auto settings = FromWire(setup->settings());
  if (!settings.ok())
    return absl::InvalidArgumentError(where + std::string(settings.status().message()));
  if (static_cast<uint32_t>(setup->c_boxes_size()) != cfg->slot_count)
    return absl::InvalidArgumentError(where + "one routing box per slot is needed");
  if (setup->camera_slot() < 1 || setup->camera_slot() > cfg->slot_count)
    return absl::InvalidArgumentError(where + "camera slot out of range");
  std::vector<Box> boxes(cfg->slot_count + 1);
  for (int i = 0; i < setup->c_boxes_size(); ++i) {
    auto b = FromWire(setup->c_boxes(i), "c_boxes");
    if (!b.ok()) return absl::InvalidArgumentError(where + std::string(b.status().message()));
    boxes[i + 1] = *b;
  }
  FrameTracer::Setup fs;
  if (cfg->texture_count > 0) {
    auto set = textures_.ForFrame(UsedTextures());
    if (!set.ok())
      return absl::FailedPreconditionError(where + std::string(set.status().message()));
    fs.textures = *std::move(set);
  }
  fs.id = setup->frame();
  fs.slot = cfg->slot;
  fs.slot_count = cfg->slot_count;
  fs.camera_slot = setup->camera_slot();
  fs.settings = *settings;
  fs.c_boxes = std::move(boxes);
  fs.geometry = geometry;
  fs.copies = std::move(copies);
  fs.materials = &cfg->materials;
  fs.lights = &cfg->lights;
  fs.owner = cfg;
  fs.element_count = setup->element_count() > 0 ? setup->element_count() : cfg->element_count;
  fs.peers = [this](Slot k) { return Peer(k); };
  fs.workers = threads_;
  fs.spread_primaries = setup->spread_primaries() && cfg->slot_count > 1;
  if (setup->issue_shares_size() > 0) {
    double sum = 0;
    bool valid = setup->issue_shares_size() == static_cast<int>(cfg->slot_count);
    for (double s : setup->issue_shares()) {
      valid &= std::isfinite(s) && s >= 0;
      sum += s;
    }
    if (!valid || !(sum > 0))
      return absl::InvalidArgumentError(absl::StrCat(
          where, "frame setup: issue_shares must be ", cfg->slot_count,
          " finite shares >= 0 with a positive sum; got ", setup->issue_shares_size()));
    fs.issue_shares.assign(setup->issue_shares().begin(), setup->issue_shares().end());
  }
  auto f = std::make_shared<FrameTracer>(std::move(fs));
  // The frame before goes after the lock is let go: its last reference
  // closes its links, which waits on their streams (and a worker sending on
  // them takes this lock for a peer's stub: TSan's lock-order report).
  std::shared_ptr<FrameTracer> previous;
  absl::MutexLock lock(&mu_);
  if (stopping_) return absl::UnavailableError(where + "node is stopping");
  previous = std::move(latest_);
  frame_ = f;
  latest_ = f;
  ++frame_generation_;
  if (options_.log)
    LogF("treeray-node", "slot %u: frame %llu started\n", cfg->slot,
         static_cast<unsigned long long>(f->id()));
  return absl::OkStatus();
}

std::vector<uint32_t> SlotHost::UsedTextures() {
  std::shared_ptr<const Config> cfg;
  std::shared_ptr<const SlotGeometry> geometry;
  std::shared_ptr<const SlotCopies> copies;
  {
    absl::MutexLock lock(&mu_);
    cfg = config_;
    geometry = geometry_;
    copies = copies_;
    const UsedTexturesCache& c = used_textures_;
    if (c.config == cfg.get() && c.geometry == geometry.get() && c.copies == copies.get())
      return c.used;
  }
  if (!cfg || cfg->texture_count == 0) return {};
  std::vector<uint32_t> used =
      SlotTextures::Used(cfg->materials, {geometry ? &geometry->elements() : nullptr,
                                          copies ? &copies->geometry().elements() : nullptr});
  absl::MutexLock lock(&mu_);
  // Kept only while what it was made from is still what the slot holds
  // (the pointers cannot be reused while these references live).
  if (config_ == cfg && geometry_ == geometry && copies_ == copies)
    used_textures_ = {cfg.get(), geometry.get(), copies.get(), used};
  return used;
}

absl::StatusOr<std::vector<uint32_t>> SlotHost::NeedTextures(uint64_t version) {
  uint64_t held_version = 0;
  Slot slot = 0;
  {
    absl::MutexLock lock(&mu_);
    if (!config_) return absl::FailedPreconditionError("need textures: node holds no scene");
    held_version = config_->scene_version;
    slot = config_->slot;
  }
  if (version != held_version)
    return absl::FailedPreconditionError(absl::StrCat("slot ", slot,
                                                      ": need textures: scene version ", version,
                                                      ", the slot holds ", held_version));
  return textures_.Settle(UsedTextures());
}

absl::StatusOr<std::shared_ptr<FrameTracer>> SlotHost::Frame(uint64_t id) {
  absl::MutexLock lock(&mu_);
  if (!frame_ || frame_->id() != id)
    return absl::FailedPreconditionError(
        absl::StrCat("slot ", config_ ? config_->slot : 0, ": no frame ", id, " here"));
  return frame_;
}

std::shared_ptr<FrameTracer> SlotHost::RunningFrame() {
  absl::MutexLock lock(&mu_);
  return frame_;
}

void SlotHost::AbortFrame(uint64_t id) {
  std::shared_ptr<FrameTracer> f;
  {
    absl::MutexLock lock(&mu_);
    if (!frame_ || frame_->id() != id) return;
    f = std::move(frame_);
  }
  CloseFrame(f);
}

wire::NodeService::Stub* SlotHost::Peer(Slot k) {
  absl::MutexLock lock(&mu_);
  if (k == 0 || k >= peers_.size()) return nullptr;
  if (!peers_[k]) peers_[k] = wire::NodeService::NewStub(options_.channels(config_->peers[k - 1]));
  return peers_[k].get();
}

absl::StatusOr<std::shared_ptr<EmbreeDevice>> SlotHost::Device() {
  absl::MutexLock lock(&mu_);
  if (!device_) {
    auto dev = EmbreeDevice::Create();
    if (!dev.ok()) return dev.status();
    device_ = *dev;
  }
  return device_;
}

uint64_t SlotHost::UsedBytes() const {
  // Film tiles kept for the next frames are freed first, and malloc's
  // free pages (sparse tiles' among them): what an edit or copies take
  // must fit beside what the node holds for its share.
  FilmTilePool::Trim();
  malloc_trim(0);
  const uint64_t now = ReadProcessMemory().resident_bytes, start = start_resident_bytes_.load();
  return now > start ? now - start : 0;
}

uint64_t SlotHost::memory_bytes() const {
  return options_.memory_bytes > 0 ? options_.memory_bytes : PhysicalMemoryBytes();
}

NodeMetrics::Gauges SlotHost::Gauges() {
  NodeMetrics::Gauges g;
  {
    absl::MutexLock lock(&mu_);
    if (config_) {
      g.slot = config_->slot;
      g.slot_count = config_->slot_count;
      g.capacity = config_->capacity;
    }
    if (geometry_) {
      g.elements = geometry_->size();
      g.store_bytes = geometry_->elements().HeapBytes();
    }
  }
  g.rays_handled = rays_handled_.load();
  g.texture_bytes = textures_.bytes();
  g.memory = RecentProcessMemory();
  return g;
}

void SlotHost::FillStatus(const ProcessMemory& memory, wire::NodeStatus& status) {
  status.set_resident_bytes(memory.resident_bytes);
  status.set_heap_in_use_bytes(memory.heap_in_use_bytes);
  status.set_heap_free_bytes(memory.heap_free_bytes);
  status.set_start_resident_bytes(start_resident_bytes_.load());
  // At most what the (up to a second old) resident set holds over the
  // start: the strip's size never counts more as free than was counted.
  const uint64_t start = start_resident_bytes_.load();
  status.set_idle_film_bytes(std::min(FilmTilePool::IdleBytes(), memory.resident_bytes > start
                                                                     ? memory.resident_bytes - start
                                                                     : 0));
  absl::MutexLock lock(&mu_);
  if (config_) {
    status.set_slot(config_->slot);
    status.set_scene_version(config_->scene_version);
    status.set_capacity(config_->capacity);
  }
  status.set_elements(geometry_ ? geometry_->size() : 0);
  status.set_rays_handled(rays_handled_.load());
  status.set_textures_held(textures_.held());
  status.set_texture_bytes(textures_.bytes());
}

void SlotHost::FillInspection(wire::NodeStatus& out) {
  wire::NodeStatus* status = &out;
  absl::MutexLock serial(&edit_mu_);
  absl::MutexLock lock(&mu_);
  status->set_edits(edits_applied_);
  if (!state_) return;
  const SlotState& s = *state_;
  ToWire(s.size() > 0 ? s.CBox() : Box(), *status->mutable_c_box());
  for (int side = 0; side < 2; ++side) {
    ToWire(s.ChildBox(side), *status->add_child_boxes());
    status->add_child_counts(s.ChildCount(side));
  }
  status->set_violation(s.Violation());
  // A tree of one slot keeps its scene whole with no state until an edit.
  bool matches = geometry_ != nullptr;
  if (matches) {
    const ElementStore& st = geometry_->elements();
    uint64_t sum = 0, squares = 0;
    for (size_t i = 0; i < st.size(); ++i) {
      const uint64_t v = uint64_t{st.id(i)} + 1;
      sum += v;
      squares += v * v;
    }
    status->set_id_sum(sum);
    status->set_id_square_sum(squares);
    if (s.rest_count() > 0) {
      Box hull;
      for (size_t i = 0; i < st.size(); ++i) hull.Extend(PaddedBox(st.Bounds(i)));
      matches = st.size() == s.size() &&
                (st.size() == 0 || (hull.lo == s.CBox().lo && hull.hi == s.CBox().hi));
    } else if (s.size() > 0 || st.size() == 0) {
      matches = st.size() == s.size();
      for (size_t i = 0; i < st.size() && matches; ++i) {
        const Box* b = s.BoxOf(st.id(i));
        const Box p = PaddedBox(st.Bounds(i));
        matches = b != nullptr && b->lo == p.lo && b->hi == p.hi;
      }
    }
  }
  status->set_store_matches(matches);
  if (geometry_) status->set_own_fingerprint(StoreFingerprint(geometry_->elements()));
  if (copies_) {
    status->set_copies_revision(copies_->revision());
    for (const SlotCopies::Source& c : copies_->sources()) {
      wire::HeldCopy& h = *status->add_copies();
      h.set_of_slot(c.slot);
      h.set_elements(c.elements);
      h.set_fingerprint(c.fingerprint);
    }
  }
}

absl::StatusOr<SlotHost::Share> SlotHost::HeldShare() {
  absl::MutexLock lock(&mu_);
  if (!config_ || !geometry_) return absl::FailedPreconditionError("node holds no scene");
  return Share{config_, geometry_};
}

absl::Status SlotHost::SetCopies(const std::shared_ptr<const Config>& cfg,
                                 std::shared_ptr<const SlotCopies> copies,
                                 const std::string& where) {
  absl::MutexLock lock(&mu_);
  if (config_ != cfg) return absl::AbortedError(where + "reconfigured while copying");
  copies_ = std::move(copies);
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const SlotHost::Config>> SlotHost::ClaimPlacement() {
  absl::MutexLock lock(&mu_);
  if (!config_) return absl::FailedPreconditionError("place: node not configured");
  if (placement_taken_)
    return absl::FailedPreconditionError(absl::StrCat(
        "slot ", config_->slot, ": place: already placed (or placing) for scene version ",
        config_->scene_version, "; a placement follows a configuration"));
  placement_taken_ = true;
  return config_;
}

void SlotHost::ReleasePlacement(const std::shared_ptr<const Config>& cfg) {
  absl::MutexLock lock(&mu_);
  if (config_ == cfg) placement_taken_ = false;
}

absl::Status SlotHost::CommitPlacement(const std::shared_ptr<const Config>& cfg,
                                       std::unique_ptr<SlotState> state,
                                       std::shared_ptr<const SlotGeometry> geometry,
                                       const std::string& where) {
  absl::MutexLock lock(&mu_);
  if (config_ != cfg) return absl::AbortedError(where + "reconfigured while placing");
  // A slot placed whole (a tree of one) keeps no interval state: with no
  // children there is nothing to balance.
  if (state) state_ = std::move(state);
  geometry_ = std::move(geometry);
  return absl::OkStatus();
}

absl::StatusOr<SlotHost::EditHold> SlotHost::HoldForEdit(const char* step, uint64_t key) {
  absl::MutexLock lock(&mu_);
  if (!config_ || !geometry_ || !state_)
    return absl::FailedPreconditionError(absl::StrCat(step, ": node holds no scene"));
  if (key == 0 || key != config_->edit_key)
    return absl::PermissionDeniedError(
        absl::StrCat("slot ", config_->slot, ": ", step,
                     ": the edit key is not this configuration's (edits come from "
                     "the coordinator that placed the scene)"));
  EditHold h;
  h.config = config_;
  h.geometry = geometry_;
  h.state = std::move(state_);
  h.where = absl::StrCat("slot ", config_->slot, ": ", step, ": ");
  return h;
}

absl::Status SlotHost::ReleaseEdit(EditHold& hold, std::shared_ptr<const SlotGeometry> geometry,
                                   bool changed) {
  absl::MutexLock lock(&mu_);
  if (config_ != hold.config) return absl::AbortedError(hold.where + "reconfigured while editing");
  // The state goes back also when the geometry failed to build: it and
  // the store then disagree, which Inspect reports and a placement repairs.
  state_ = std::move(hold.state);
  geometry_ = std::move(geometry);
  if (hold.new_config) {
    retired_configs_.push_back(config_);
    config_ = hold.new_config;
  }
  if (changed) ++edits_applied_;
  return absl::OkStatus();
}

}  // namespace treeray
