#include "cli/frame_report.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <optional>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "cli/cli_flags.h"
#include "cluster/frame_stats.h"
#include "common/image.h"
#include "common/process_memory.h"

namespace treeray {

nlohmann::json StatsJson(const FrameResult& r, uint64_t degenerate_dropped, RecursionMode mode,
                         double load_s, double wall_s) {
  const TraceCounters& c = r.stats.counters;
  nlohmann::json j;
  j["image"] = {{"width", r.image.width}, {"height", r.image.height}, {"spp", r.stats.spp}};
  j["mode"] = RecursionModeName(mode);
  j["nodes"] = r.stats.nodes;
  j["camera_slot"] = r.stats.camera_slot;
  j["threads"] = r.stats.threads;
  j["elements"] = r.stats.elements;
  j["degenerate_dropped"] = degenerate_dropped;
  j["events"] = r.stats.events;  // nodes the frame lost and how each was replaced
  j["seconds"] = {{"wall", wall_s},
                  {"load", load_s},
                  {"setup", r.stats.setup_seconds},
                  {"trace", r.stats.trace_seconds}};
  nlohmann::json rays;
  for (int t = 0; t < kRayTypeCount; ++t) rays[RayTypeName(static_cast<RayType>(t))] = c.rays[t];
  rays["total"] = c.TotalRays();
  j["rays"] = rays;
  j["hits"] = c.hits;
  j["misses"] = c.misses;
  j["shadow_blocked"] = c.shadow_blocked;
  const SlotCounters& t = r.stats.totals;
  const double total_rays = std::max<double>(1, c.TotalRays());
  j["node_visits_per_ray"] = t.visits / total_rays;
  j["hops_per_ray"] = t.forwards / total_rays;
  j["seconds"]["first_pixel"] = load_s + r.stats.first_pixel_seconds;
  j["peak_in_flight"] = r.stats.peak_in_flight;  // packets, as the polls counted
  j["return_packets"] = t.returns;
  // Rays whose route search began in a private area below the root.
  j["private_area_starts"] = t.private_starts;
  // Rays tested against ancestors' sets copied to their slot.
  j["copy_tests"] = t.copy_tests;
  j["peak_waiting"] = t.peak_waiting;
  j["peak_inbox_packets"] = t.peak_inbox;
  j["peak_queued_bytes"] = t.peak_queued_bytes;
  // Daemons: the sum of their processes' CPU in the frame; embedded: the
  // one process's (every slot measured it), see coordinator/embedded_cluster.cc.
  j["cpu_seconds"] = r.stats.cpu_seconds;
  // This process's peak resident set, the image written (the CLI's, with
  // --coordinator: what a film that follows the strip leaves it).
  j["peak_resident_bytes"] = ReadProcessMemory().peak_resident_bytes;
  j["cpu_us_per_ray"] = 1e6 * r.stats.cpu_seconds / total_rays;
  // The slots' own thread CPU (their workers and streams): what one slot
  // per machine would spend, and the speedup that would give.
  const double slot_cpu = SlotCpuSum(r.stats);
  j["slot_cpu_seconds"] = slot_cpu;
  j["slot_cpu_max_seconds"] = SlotCpuMax(r.stats);
  j["slot_cpu_us_per_ray"] = 1e6 * slot_cpu / total_rays;
  j["modelled_speedup"] = ModelledSpeedup(r.stats);
  if (r.balance.probes > 0)
    j["work_balance"] = {{"probes", r.balance.probes},
                         {"placements", r.balance.placements},
                         {"seconds", r.balance.seconds},
                         {"first_modelled_speedup", r.balance.first_speedup}};
  nlohmann::json slots = nlohmann::json::array();
  for (size_t k = 0; k < r.stats.per_slot.size(); ++k) {
    const SlotCounters& s = r.stats.per_slot[k];
    slots.push_back({{"slot", k + 1},
                     {"visits", s.visits},
                     {"forwards", s.forwards},
                     {"returns", s.returns},
                     {"rays_started", s.trace.TotalRays()},
                     {"hits_shaded", s.trace.hits},
                     {"busy_seconds", s.busy_seconds},
                     {"cpu_seconds", s.slot_cpu_seconds},
                     {"cpu_share", slot_cpu > 0 ? s.slot_cpu_seconds / slot_cpu : 0.0}});
    if (k < r.stats.texture_bytes.size()) slots.back()["texture_bytes"] = r.stats.texture_bytes[k];
  }
  j["slots"] = slots;
  uint64_t ray_packets = 0, ray_bytes = 0, return_packets = 0, return_bytes = 0;
  nlohmann::json links = nlohmann::json::array();
  const size_t n1 = r.stats.per_slot.size() + 1;
  for (size_t i = 0; i < r.stats.links.size(); ++i) {
    const LinkTraffic& l = r.stats.links[i];
    if (l.ray_packets + l.return_packets == 0) continue;
    ray_packets += l.ray_packets;
    ray_bytes += l.ray_bytes;
    return_packets += l.return_packets;
    return_bytes += l.return_bytes;
    links.push_back({{"from", i / n1},
                     {"to", i % n1},
                     {"ray_packets", l.ray_packets},
                     {"ray_bytes", l.ray_bytes},
                     {"return_packets", l.return_packets},
                     {"return_bytes", l.return_bytes}});
  }
  j["links"] = links;
  j["forwarded_rays"] = ray_packets;
  j["bytes_per_forwarded_ray"] = ray_packets ? static_cast<double>(ray_bytes) / ray_packets : 0.0;
  j["return_packets_sent"] = return_packets;
  j["bytes_per_return_packet"] =
      return_packets ? static_cast<double>(return_bytes) / return_packets : 0.0;
  j["mrays_per_second"] =
      r.stats.trace_seconds > 0 ? c.TotalRays() / r.stats.trace_seconds / 1e6 : 0;
  return j;
}

int Report(const std::string& out, const FrameResult& result, uint64_t degenerate,
           RecursionMode mode, double load_s, double wall_s) {
  const TraceCounters& c = result.stats.counters;
  std::printf(
      "treeray: %s %dx%d spp %d: %.3f s wall; rays primary %llu, shadow %llu, reflected %llu, "
      "refracted %llu; %.2f Mrays/s; %llu elements (%llu degenerate dropped); %d nodes\n",
      out.c_str(), result.image.width, result.image.height, result.stats.spp, wall_s,
      static_cast<unsigned long long>(c.rays[0]), static_cast<unsigned long long>(c.rays[1]),
      static_cast<unsigned long long>(c.rays[2]), static_cast<unsigned long long>(c.rays[3]),
      result.stats.trace_seconds > 0 ? c.TotalRays() / result.stats.trace_seconds / 1e6 : 0.0,
      static_cast<unsigned long long>(result.stats.elements),
      static_cast<unsigned long long>(degenerate), result.stats.nodes);
  const std::string stats_path = absl::GetFlag(FLAGS_stats);
  if (!stats_path.empty()) {
    std::ofstream f(stats_path);
    f << StatsJson(result, degenerate, mode, load_s, wall_s).dump(2) << "\n";
    if (!f) return Fail(absl::InternalError(absl::StrCat(stats_path, ": cannot write stats")));
  }
  return 0;
}

namespace {

// Writes `image` (when given) to `out`, says so or why not on `line`, and
// prints the line.
void SayAndWrite(std::string line, const Image* image, const std::string& out) {
  if (image != nullptr) {
    if (absl::Status st = WriteImage(*image, out); !st.ok())
      absl::StrAppend(&line, "; not written: ", st.message());
    else
      absl::StrAppend(&line, " -> ", out);
  }
  std::printf("%s\n", line.c_str());
  std::fflush(stdout);
}

}  // namespace

std::function<void(const PassImage&)> PassWriter(const std::string& out) {
  auto previous = std::make_shared<std::optional<Image>>();
  return [out, previous](const PassImage& p) {
    std::string line = absl::StrFormat("treeray: pass %d/%d: %d of %d spp, %.2f s", p.pass,
                                       p.passes, p.samples, p.spp, p.seconds);
    if (previous->has_value()) {
      if (auto d = CompareImages(**previous, *p.image); d.ok())
        absl::StrAppend(&line,
                        absl::StrFormat("; pass %d's estimated error: RMSE %.3g (PSNR %.1f dB)",
                                        p.pass - 1, d->rmse, d->psnr));
    }
    // The last is written as a one-pass frame is.
    SayAndWrite(line, p.pass < p.passes ? p.image : nullptr, out);
    *previous = *p.image;
  };
}

std::function<void(const PassImage&)> TileWriter(const std::string& out) {
  return [out](const PassImage& p) {
    const bool last = p.tile == p.tiles && (p.pass == p.passes || p.passes > 1);
    std::string line = absl::StrFormat("treeray: tile %d/%d of pass %d/%d: pixels %u..%u, %.2f s",
                                       p.tile, p.tiles, p.pass, p.passes, p.first_pixel,
                                       p.first_pixel + p.pixel_count - 1, p.seconds);
    SayAndWrite(line, last ? nullptr : p.image, out);
  };
}

}  // namespace treeray
