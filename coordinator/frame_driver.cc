#include "coordinator/frame_driver.h"

#include <algorithm>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "cluster/film_tile_pool.h"
#include "cluster/film_wire.h"
#include "cluster/scene_wire.h"
#include "cluster/share_bytes.h"
#include "common/log_line.h"
#include "common/status_macros.h"
#include "coordinator/node_calls.h"
#include "coordinator/pass_sums.h"

namespace treeray {

namespace {

// A slice's figures added to those of the frame's slices before it.
void AddSliceStats(FrameStats& part, FrameStats& s) {
  s.setup_seconds += part.setup_seconds;
  s.trace_seconds += part.trace_seconds;
  s.cpu_seconds += part.cpu_seconds;
  s.peak_in_flight = std::max(s.peak_in_flight, part.peak_in_flight);
  s.totals.Add(part.totals);
  for (size_t i = 0; i < s.per_slot.size() && i < part.per_slot.size(); ++i)
    s.per_slot[i].Add(part.per_slot[i]);
  for (size_t i = 0; i < s.links.size() && i < part.links.size(); ++i)
    s.links[i].Add(part.links[i]);
  for (std::string& e : part.events) s.events.push_back(std::move(e));
  if (!part.texture_bytes.empty()) s.texture_bytes = std::move(part.texture_bytes);
}

FrameSettings SettingsFor(const Scene& scene, const FrameRequest& request,
                          const FrameSlice& slice) {
  FrameSettings settings;
  settings.image = scene.image;
  settings.camera = scene.camera;
  settings.render = scene.render;
  settings.mode = request.mode;
  if (request.width > 0) settings.image.width = request.width;
  if (request.height > 0) settings.image.height = request.height;
  if (request.spp > 0) settings.render.spp = request.spp;
  settings.sample_first = slice.sample_first;
  settings.sample_count = slice.sample_count;
  settings.pixel_first = slice.pixel_first;
  settings.pixel_count = slice.pixel_count;
  return settings;
}

// The frame's counters summed over its slots, and its image from the sums.
void Finish(const FrameSettings& settings, std::shared_ptr<Film> sums, FrameResult& result) {
  FrameStats& stats = result.stats;
  for (const SlotCounters& s : stats.per_slot) stats.totals.Add(s);
  stats.counters = stats.totals.trace;
  stats.cpu_seconds = stats.totals.cpu_seconds;
  if (settings.pixel_count == 0) {
    result.image = Image(settings.image.width, settings.image.height);
    const double samples = settings.end_sample() - settings.first_sample();
    for (uint32_t i = 0; i < sums->pixels(); ++i) result.image.pixels[i] = sums->Value(i) / samples;
  } else {
    // A slice's caller reads its pixels from the sums; no whole frame here.
    result.image.width = settings.image.width;
    result.image.height = settings.image.height;
  }
  result.sums = std::move(sums);
}

}  // namespace

absl::StatusOr<FrameResult> FrameDriver::TrySlice(const FrameRequest& request,
                                                  const FrameSlice& slice, TreeLayout& layout) {
  const auto t0 = Clock::now();
  const Slot n = options_.nodes;
  const HeldScene::Snapshot held = scene_.Get();
  if (slice.scene_version != 0 && held.version != slice.scene_version)
    return absl::FailedPreconditionError(
        "render: the scene was replaced during this progressive or tiled frame; render again");
  const std::vector<Member> members = members_.Members();  // holds the stubs
  std::vector<wire::NodeService::Stub*> stubs;
  for (const Member& m : members) stubs.push_back(m.stub.get());
  TR_RETURN_IF_ERROR(PlaceIfNeeded(held, members, layout));

  const SceneSource& source = *held.source;
  const FrameSettings settings = SettingsFor(source.scene(), request, slice);
  const Slot camera_slot = layout.CameraSlot(source.scene().camera.position, n);
  const uint64_t frame = ++frame_id_;
  wire::FrameSetup setup;
  setup.set_frame(frame);
  ToWire(settings, *setup.mutable_settings());
  setup.set_camera_slot(camera_slot);
  for (Slot k = 1; k <= n; ++k) ToWire(layout.c_boxes[k], *setup.add_c_boxes());
  setup.set_element_count(static_cast<uint32_t>(source.element_count()));
  if (layout.copies_revision == layout.revision) setup.set_copies_revision(layout.copies_revision);
  setup.set_spread_primaries(options_.spread_primaries && n > 1);
  if (setup.spread_primaries() && layout.issue_shares.size() == n)
    for (double s : layout.issue_shares) setup.add_issue_shares(s);
  auto abort = [&](absl::Status why) {
    wire::FrameQuery q;
    q.set_frame(frame);
    for (Slot k = 1; k <= n; ++k) {
      wire::Empty empty;
      auto ctx = CallContext(absl::Seconds(1));
      (void)stubs[k - 1]->AbortFrame(ctx.get(), q, &empty);
    }
    return why;
  };
  TR_ASSIGN_OR_RETURN(std::vector<uint64_t> texture_bytes,
                      placement_.EnsureTextures(stubs, source.scene().textures, held.version));
  if (absl::Status st = StartEverywhere(stubs, setup, camera_slot); !st.ok()) return abort(st);
  FrameResult result;
  result.stats.setup_seconds = SecondsSince(t0);
  result.stats.texture_bytes = std::move(texture_bytes);
  const auto t1 = Clock::now();

  const uint64_t pixels_total = static_cast<uint64_t>(settings.image.width) * settings.image.height;
  if (absl::Status st = AwaitFrameEnd(stubs, frame, settings.first_pixel(), pixels_total, request,
                                      &result.stats.peak_in_flight);
      !st.ok())
    return abort(st);
  result.stats.trace_seconds = SecondsSince(t1);

  // Each node's pixel sums and counters; the sums add exactly in any order.
  auto sums = std::make_shared<Film>(static_cast<uint32_t>(pixels_total));
  double first_pixel = -1;
  if (absl::Status st =
          CollectFrames(stubs, frame, pixels_total, *sums, result.stats, &first_pixel);
      !st.ok())
    return abort(st);
  result.stats.first_pixel_seconds = result.stats.setup_seconds + std::max(0.0, first_pixel);
  result.stats.nodes = static_cast<int>(n);
  result.stats.camera_slot = camera_slot;
  result.stats.elements = source.element_count();
  result.stats.spp = settings.render.spp;
  Finish(settings, std::move(sums), result);
  return result;
}

absl::StatusOr<FrameRequest> FrameDriver::Resolve(const FrameRequest& request,
                                                  uint64_t* version) const {
  FrameRequest fixed = request;
  const HeldScene::Snapshot held = scene_.Get();
  if (!held.source) return absl::FailedPreconditionError("render: no scene is loaded");
  const Scene& scene = held.source->scene();
  if (fixed.spp <= 0) fixed.spp = scene.render.spp;
  if (fixed.width <= 0) fixed.width = scene.image.width;
  if (fixed.height <= 0) fixed.height = scene.image.height;
  *version = held.version;
  const int spp = fixed.spp;
  const uint64_t pixels = static_cast<uint64_t>(fixed.width) * static_cast<uint64_t>(fixed.height);
  if (request.passes < 1 || request.passes > spp)
    return absl::InvalidArgumentError(absl::StrCat("passes: ", request.passes,
                                                   " is not between 1 and the frame's ", spp,
                                                   " samples per pixel"));
  if (request.tiles < 1 || static_cast<uint64_t>(request.tiles) > std::min<uint64_t>(pixels, 65536))
    return absl::InvalidArgumentError(absl::StrCat("tiles: ", request.tiles,
                                                   " is not between 1 and the frame's ", pixels,
                                                   " pixels (at most 65536)"));
  return fixed;
}

absl::StatusOr<FrameResult> FrameDriver::Render(const FrameRequest& request, TreeLayout& layout) {
  int recoveries = 0;
  if (request.on_rows) {
    if (request.passes != 1 || request.tiles != 1)
      return absl::InvalidArgumentError("render: rows stream only from a one-pass, untiled frame");
    return RenderInStrips(request, layout);
  }
  if (request.passes == 1 && request.tiles == 1 && !request.on_pixels)
    return RenderSlice(request, FrameSlice{}, &recoveries, layout);
  // Every slice traces the scene loaded now, at the size and spp resolved now.
  uint64_t version = 0;
  TR_ASSIGN_OR_RETURN(const FrameRequest fixed, Resolve(request, &version));
  const int width = fixed.width, height = fixed.height, spp = fixed.spp;
  const uint64_t pixels = static_cast<uint64_t>(width) * static_cast<uint64_t>(height);
  const auto t0 = Clock::now();
  // Placed first, so that each node's room for a strip is what its share
  // leaves (as RenderInStrips).
  (void)PlaceIfNeeded(scene_.Get(), members_.Members(), layout);
  const double place_s = SecondsSince(t0);
  const uint64_t strip_pixels = std::min<uint64_t>(StripPixels(), kStripPixels);
  // The sums of the passes so far wait on disk between passes; with
  // on_pixels nothing here holds more than a strip.
  std::unique_ptr<PassSums> stored;
  if (request.passes > 1) {
    TR_ASSIGN_OR_RETURN(stored, PassSums::Create(pixels));
  }
  const bool whole = !request.on_pixels;
  FrameResult out;
  out.image.width = width;
  out.image.height = height;
  if (whole) out.image = Image(width, height);
  FrameRequest tracked = fixed;
  uint64_t pixels_before = 0, rays_before = 0;
  if (fixed.progress)
    tracked.progress = [&](uint64_t issued, uint64_t, uint64_t rays) {
      fixed.progress(pixels_before + issued, pixels, rays_before + rays);
    };
  bool first_part = true;
  std::vector<ExactSum> sums;
  std::vector<Vec3> values;
  const auto sample_at = [&](int k) { return static_cast<int>(int64_t{spp} * k / request.passes); };
  for (int k = 0; k < request.passes; ++k) {
    const int first = sample_at(k), end = sample_at(k + 1);
    const bool last_pass = k + 1 == request.passes;
    for (int t = 0; t < request.tiles; ++t) {
      const uint64_t p0 = pixels * static_cast<uint64_t>(t) / static_cast<uint64_t>(request.tiles);
      const uint64_t p1 =
          pixels * static_cast<uint64_t>(t + 1) / static_cast<uint64_t>(request.tiles);
      auto where = [&](const absl::Status& st) {
        return absl::Status(
            st.code(),
            absl::StrCat(
                "pass ", k + 1, " of ", request.passes,
                request.tiles > 1 ? absl::StrCat(", tile ", t + 1, " of ", request.tiles) : "",
                ": ", st.message()));
      };
      for (uint64_t s0 = p0; s0 < p1; s0 += strip_pixels) {
        const uint64_t count = std::min<uint64_t>(strip_pixels, p1 - s0);
        const FrameSlice slice{first, end - first, static_cast<uint32_t>(s0),
                               static_cast<uint32_t>(count), version};
        pixels_before = s0;
        auto part = RenderSlice(tracked, slice, &recoveries, layout);
        if (!part.ok()) return where(part.status());
        if (part->sums->pixels() != pixels)
          return absl::InternalError(absl::StrCat("render: a slice came back with ",
                                                  part->sums->pixels(), " pixels of the frame's ",
                                                  pixels));
        rays_before += part->stats.counters.TotalRays();
        if (first_part)
          out.stats = part->stats;
        else
          AddSliceStats(part->stats, out.stats);
        first_part = false;
        // The strip's sums over the samples so far: the passes before, then this one's.
        sums.assign(count, ExactSum());
        part->sums->ForEachPixel([&](uint32_t p, const ExactSum& sum) {
          if (p >= s0 && p < s0 + count) sums[p - s0].Add(sum);
        });
        part->sums.reset();
        if (k > 0) {
          if (absl::Status st = stored->AddStored(s0, count, sums.data()); !st.ok())
            return where(st);
        }
        if (stored && !last_pass) {
          if (absl::Status st = stored->Store(s0, count, sums.data()); !st.ok()) return where(st);
        }
        // The strip's pixels now hold `end` samples; the others keep theirs.
        values.resize(count);
        for (uint64_t i = 0; i < count; ++i) values[i] = sums[i].Value() / static_cast<double>(end);
        if (whole)
          std::copy(values.begin(), values.end(), out.image.pixels.begin() + s0);
        else
          request.on_pixels(PixelSpan{width, height, s0, count, values.data()});
      }
      if (request.tiles > 1 && request.on_tile)
        request.on_tile(PassImage{k + 1, request.passes, end, spp, SecondsSince(t0),
                                  whole ? &out.image : nullptr, t + 1, request.tiles,
                                  static_cast<uint32_t>(p0), static_cast<uint32_t>(p1 - p0)});
    }
    if (request.on_pass)
      request.on_pass(PassImage{k + 1, request.passes, end, spp, SecondsSince(t0),
                                whole ? &out.image : nullptr});
  }
  out.stats.setup_seconds += place_s;  // the frame's setup includes its placement
  out.stats.counters = out.stats.totals.trace;
  out.stats.spp = spp;
  out.stats.passes = request.passes;
  return out;
}

absl::Status FrameDriver::PlaceIfNeeded(const HeldScene::Snapshot& held,
                                        const std::vector<Member>& members, TreeLayout& layout) {
  TR_RETURN_IF_ERROR(placement_.CheckReady());
  std::vector<wire::NodeService::Stub*> stubs;
  bool need_place = false;
  for (const Member& m : members) {
    stubs.push_back(m.stub.get());
    need_place |= m.placed_version != held.version;
  }
  TR_RETURN_IF_ERROR(placement_.EnsurePlaced(stubs, need_place, layout));
  // Before a frame's strips are sized: the copies take memory too.
  placement_.EnsureCopies(stubs, layout);
  return absl::OkStatus();
}

uint64_t FrameDriver::StripPixels() const {
  // A strip's sums on a node take kFilmBytesPerPixel for each pixel it
  // touches (any node may touch any); they get a third of what the node's
  // --memory leaves over what it holds now (its resident set over its
  // start-up one, less the film tiles it keeps for the next films) and the
  // placement window, the rest being the frame's packets and buffers, less
  // the chunk film tiles are being cut from (cluster/film_tile_pool.h).
  // (A half left the packets too little: a slot's inbox alone may hold
  // some 7 MB of decoded rays, and a capped daemon's frame went 0.07 MB
  // past its --memory in PlacementCaps.AnEdit... on a loaded machine.)
  uint64_t room = uint64_t{kStripPixels} * kFilmBytesPerPixel;
  for (const Member& m : members_.Members()) {
    if (m.memory_bytes == 0 || !m.stub) continue;
    wire::NodeStatus st;
    auto ctx = CallContext(options_.rpc_deadline);
    if (!m.stub->GetStatus(ctx.get(), wire::Empty(), &st).ok()) continue;  // the frame will say
    const uint64_t counted = st.start_resident_bytes() + st.idle_film_bytes();
    const uint64_t used = st.resident_bytes() - std::min(st.resident_bytes(), counted);
    const uint64_t held = used + PlacementWindowBytes(m.memory_bytes);
    const uint64_t part = m.memory_bytes > held ? (m.memory_bytes - held) / 3 : 0;
    // The film tiles' chunk being cut is resident beyond the tiles in use.
    room = std::min(room, part > FilmTilePool::kChunkBytes ? part - FilmTilePool::kChunkBytes : 0);
  }
  return std::max<uint64_t>(4096, room / kFilmBytesPerPixel);
}

absl::StatusOr<FrameResult> FrameDriver::RenderInStrips(const FrameRequest& request,
                                                        TreeLayout& layout) {
  uint64_t version = 0;
  TR_ASSIGN_OR_RETURN(const FrameRequest fixed, Resolve(request, &version));
  const int width = fixed.width, height = fixed.height, spp = fixed.spp;
  // Placed first, so that each node's room for a strip is what its share
  // leaves; a failure here is the first strip's to report (and recover).
  const auto t0 = Clock::now();
  (void)PlaceIfNeeded(scene_.Get(), members_.Members(), layout);
  const double place_s = SecondsSince(t0);
  const int rows_per_strip =
      std::max<int>(1, static_cast<int>(std::min<uint64_t>(StripPixels(), kStripPixels) / width));
  int recoveries = 0;
  FrameResult out;
  std::vector<Vec3> strip;
  // Progress over the whole frame: the strips before, then this one's.
  FrameRequest tracked = fixed;
  uint64_t pixels_before = 0, rays_before = 0;
  if (fixed.progress)
    tracked.progress = [&](uint64_t issued, uint64_t, uint64_t rays) {
      fixed.progress(pixels_before + issued,
                     static_cast<uint64_t>(width) * static_cast<uint64_t>(height),
                     rays_before + rays);
    };
  for (int row = 0; row < height; row += rows_per_strip) {
    const int rows = std::min(rows_per_strip, height - row);
    const uint32_t p0 = static_cast<uint32_t>(row) * static_cast<uint32_t>(width);
    const uint32_t count = static_cast<uint32_t>(rows) * static_cast<uint32_t>(width);
    pixels_before = p0;
    auto part = RenderSlice(tracked, FrameSlice{0, spp, p0, count, version}, &recoveries, layout);
    if (!part.ok())
      return absl::Status(part.status().code(),
                          absl::StrCat("rows ", row, "..", row + rows - 1, " of ", height, ": ",
                                       part.status().message()));
    rays_before += part->stats.counters.TotalRays();
    if (row == 0)
      out.stats = part->stats;
    else
      AddSliceStats(part->stats, out.stats);
    // The one-pass frame's arithmetic (Finish): the sum over its samples.
    strip.resize(count);
    for (uint32_t i = 0; i < count; ++i)
      strip[i] = part->sums->Value(p0 + i) / static_cast<double>(spp);
    part->sums.reset();
    TR_RETURN_IF_ERROR(request.on_rows(ImageRows{width, height, row, rows, strip.data()}));
  }
  out.stats.setup_seconds += place_s;  // the frame's setup includes its placement
  out.stats.counters = out.stats.totals.trace;
  out.stats.spp = spp;
  out.stats.passes = 1;
  out.image.width = width;
  out.image.height = height;
  return out;
}

absl::StatusOr<FrameResult> FrameDriver::RenderSlice(const FrameRequest& request,
                                                     const FrameSlice& slice,
                                                     int* recoveries_so_far, TreeLayout& layout) {
  const absl::Duration wait =
      request.wait_for_node > absl::ZeroDuration() ? request.wait_for_node : options_.wait_for_node;
  // How far the frame got, for the report of a loss.
  uint64_t issued = 0, total = 0;
  FrameRequest tracked = request;
  tracked.progress = [&](uint64_t i, uint64_t t, uint64_t rays) {
    issued = i;
    total = t;
    if (request.progress) request.progress(i, t, rays);
  };
  std::vector<std::string> events;
  for (int& recoveries = *recoveries_so_far;; ++recoveries) {
    issued = total = 0;
    auto result = TrySlice(tracked, slice, layout);
    if (result.ok()) {
      result->stats.events = std::move(events);
      return result;
    }
    // Bad input, a cancel or a full cluster are not a lost node.
    const absl::StatusCode code = result.status().code();
    if (code != absl::StatusCode::kUnavailable && code != absl::StatusCode::kDeadlineExceeded &&
        code != absl::StatusCode::kInternal && code != absl::StatusCode::kAborted)
      return result.status();
    const std::vector<std::pair<Slot, std::string>> lost = members_.LostSlots();
    if (lost.empty()) return result.status();
    if (recoveries >= options_.max_recoveries)
      return absl::UnavailableError(
          absl::StrCat("render: gave up after losing ", recoveries,
                       " nodes in one frame; last: ", result.status().message()));
    // The frame is re-run whole on the repaired tree: every sample is a
    // function of the scene and the pixel alone, so the image is the one
    // an undisturbed frame makes.
    const std::string at =
        total > 0 ? absl::StrCat(issued * 100 / total, " %") : "the frame's start";
    TR_ASSIGN_OR_RETURN(std::vector<std::string> repaired,
                        Recover(lost, at, wait, result.status(), layout));
    for (std::string& event : repaired) {
      if (options_.log) LogF("treeray-coordinator", "%s\n", event.c_str());
      if (request.event) request.event(event);
      events.push_back(std::move(event));
    }
  }
}

absl::StatusOr<std::vector<std::string>> FrameDriver::Recover(
    const std::vector<std::pair<Slot, std::string>>& lost, const std::string& at,
    absl::Duration wait, const absl::Status& why, TreeLayout& layout) {
  const auto t0 = Clock::now();
  std::vector<std::string> how;
  for (const auto& [k, address] : lost) {
    auto replaced = members_.ReplaceNode(k, address, wait);
    if (!replaced.ok())
      return absl::Status(replaced.status().code(),
                          absl::StrCat(replaced.status().message(), " (", why.message(), ")"));
    how.push_back(*std::move(replaced));
  }
  // Refilled from the kept scene now, so that the time said is the repair's.
  const std::vector<Member> members = members_.Members();
  std::vector<wire::NodeService::Stub*> stubs;
  for (const Member& m : members) stubs.push_back(m.stub.get());
  absl::Status refilled = placement_.CheckReady();
  if (refilled.ok()) refilled = placement_.EnsurePlaced(stubs, true, layout);
  if (!refilled.ok())
    return absl::Status(refilled.code(),
                        absl::StrCat("slot ", lost.front().first, " lost at ", at,
                                     ": refilling the tree failed: ", refilled.message()));
  const double seconds = SecondsSince(t0);
  std::vector<std::string> events;
  for (size_t i = 0; i < lost.size(); ++i)
    events.push_back(absl::StrCat("slot ", lost[i].first, " lost at ", at, ", ", how[i],
                                  absl::StrFormat(" in %.1f s", seconds)));
  return events;
}

absl::Status FrameDriver::StartEverywhere(const std::vector<wire::NodeService::Stub*>& stubs,
                                          const wire::FrameSetup& setup, Slot camera_slot) {
  const Slot n = options_.nodes;
  // Every other node at once, then the camera's: all must be ready for its rays.
  std::vector<Slot> others;
  for (Slot k = 1; k <= n; ++k)
    if (k != camera_slot) others.push_back(k);
  for (const std::vector<Slot>& group : {others, std::vector<Slot>{camera_slot}}) {
    std::vector<wire::Empty> empty;
    const std::vector<grpc::Status> st =
        CallEach(group, CallContexts(group.size(), options_.rpc_deadline), empty,
                 [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
                   return stubs[k - 1]->AsyncStartFrame(ctx, setup, cq);
                 });
    for (size_t i = 0; i < group.size(); ++i)
      if (!st[i].ok()) return members_.NodeError(group[i], "start frame", st[i]);
  }
  return absl::OkStatus();
}

absl::Status FrameDriver::AwaitFrameEnd(const std::vector<wire::NodeService::Stub*>& stubs,
                                        uint64_t frame, uint64_t first_pixel, uint64_t pixels_total,
                                        const FrameRequest& request, uint64_t* peak_in_flight) {
  const Slot n = options_.nodes;
  // Poll until every issuing node has issued everything and, in two polls
  // running, every packet sent has been handled (counts are monotone, so an
  // unchanged equal total means none was in flight in between).
  int64_t in_flight = 0;
  uint64_t prev_sent = ~0ull, prev_handled = ~0ull;
  std::vector<Slot> all_slots;
  for (Slot k = 1; k <= n; ++k) all_slots.push_back(k);
  // A poll is an RPC to every node: with many slots it comes less often,
  // so that polling stays a small share of the frame's CPU (255 slots
  // polled every 2 ms took more CPU than tracing). The camera's view of
  // the packets in flight is that much older; it counts what it issued
  // since.
  const absl::Duration poll_interval =
      options_.poll_interval * std::max<int>(1, static_cast<int>(n) / 16);
  for (;;) {
    std::this_thread::sleep_for(absl::ToChronoNanoseconds(poll_interval));
    wire::FrameQuery q;
    q.set_frame(frame);
    q.set_cluster_in_flight(in_flight);
    uint64_t sent = 0, handled = 0, rays = 0, issued = first_pixel;
    bool issuing_done = true;
    absl::Status unreachable, reported;
    std::vector<wire::FrameState> states;
    const std::vector<grpc::Status> rpcs =
        CallEach(all_slots, CallContexts(n, options_.rpc_deadline), states,
                 [&](Slot k, grpc::ClientContext* ctx, grpc::CompletionQueue* cq) {
                   return stubs[k - 1]->AsyncPoll(ctx, q, cq);
                 });
    for (Slot k = 1; k <= n; ++k) {
      const wire::FrameState& st = states[k - 1];
      const grpc::Status& rpc = rpcs[k - 1];
      if (!rpc.ok()) {
        unreachable.Update(members_.NodeError(k, "poll", rpc));
        continue;
      }
      if (!st.error().empty())
        reported.Update(absl::InternalError(absl::StrCat(members_.Where(k), ": ", st.error())));
      sent += st.sent();
      handled += st.handled();
      rays += st.rays_traced();
      issuing_done &= st.issuing_done();  // a slot that issues nothing says it is done
      issued += st.pixels_issued();
    }
    if (!unreachable.ok()) return unreachable;
    if (!reported.ok()) return ReportedError(stubs, reported);
    if (request.progress) request.progress(issued, pixels_total, rays);
    if (request.cancelled && request.cancelled())
      return absl::CancelledError("render: the client went away; frame abandoned");
    in_flight = static_cast<int64_t>(sent - std::min(sent, handled));
    *peak_in_flight = std::max<uint64_t>(*peak_in_flight, static_cast<uint64_t>(in_flight));
    if (issuing_done && sent == handled && sent == prev_sent && handled == prev_handled)
      return absl::OkStatus();
    prev_sent = sent;
    prev_handled = handled;
  }
}

absl::Status FrameDriver::ReportedError(const std::vector<wire::NodeService::Stub*>& stubs,
                                        const absl::Status& reported) const {
  // A broken stream names its peer's slot; if that node is gone, say so.
  for (Slot k = 1; k <= options_.nodes; ++k) {
    wire::NodeStatus st;
    auto ctx = CallContext(absl::Seconds(1));
    const grpc::Status rpc = stubs[k - 1]->GetStatus(ctx.get(), wire::Empty(), &st);
    if (!rpc.ok())
      return absl::UnavailableError(absl::StrCat(members_.Where(k),
                                                 " is unreachable: ", rpc.error_message(), " (",
                                                 reported.message(), ")"));
  }
  return reported;
}

absl::Status FrameDriver::CollectFrames(const std::vector<wire::NodeService::Stub*>& stubs,
                                        uint64_t frame, uint64_t pixels_total, Film& film,
                                        FrameStats& stats, double* first_pixel) {
  const Slot n = options_.nodes;
  // Each node's pixel sums and counters; the sums add exactly in any order.
  stats.per_slot.resize(n);
  stats.links.resize(static_cast<size_t>(n + 1) * (n + 1));
  for (Slot k = 1; k <= n; ++k) {
    wire::FrameQuery q;
    q.set_frame(frame);
    auto ctx = CallContext(absl::Minutes(5));
    auto reader = stubs[k - 1]->CollectFrame(ctx.get(), q);
    wire::FrameOutput out;
    absl::Status bad;
    while (reader->Read(&out)) {
      if (out.has_tile()) {
        if (absl::Status st = AddFromWire(out.tile(), pixels_total, film); !st.ok())
          bad = absl::Status(st.code(), absl::StrCat(members_.Where(k), ": ", st.message()));
      } else if (out.has_stats()) {
        const wire::NodeFrameStats& s = out.stats();
        stats.per_slot[k - 1] = FromWire(s.counters());
        if (s.first_pixel_seconds() >= 0 &&
            (*first_pixel < 0 || s.first_pixel_seconds() < *first_pixel))
          *first_pixel = s.first_pixel_seconds();
        for (const wire::LinkTraffic& l : s.links()) {
          if (l.to() > n) continue;
          stats.links[static_cast<size_t>(k) * (n + 1) + l.to()].Add(FromWire(l));
        }
      }
    }
    const grpc::Status st = reader->Finish();
    if (!st.ok()) return members_.NodeError(k, "collect", st);
    if (!bad.ok()) return bad;
  }
  return absl::OkStatus();
}

}  // namespace treeray
