// The treeray CLI: `treeray render SCENE -o OUT [flags]`.
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/synchronization/mutex.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/flag_names.h"
#include "coordinator/frame_renderer.h"
#include "coordinator/progress_bar.h"
#include "common/animation.h"
#include "common/scene_edits.h"
#include "common/scene_loader.h"
#include "common/scene_tree.h"
#include "coordinator/remote_client.h"
#include "coordinator/tree_report.h"
#include "node/transport_flags.h"

ABSL_FLAG(std::string, o, "", "output image (.png, .jpg, .exr, .pfm)");
ABSL_FLAG(std::string, output, "", "same as -o");
ABSL_FLAG(int, width, 0, "override image.width");
ABSL_FLAG(int, height, 0, "override image.height");
ABSL_FLAG(int, spp, 0, "override render.spp");
ABSL_FLAG(int, threads, 0, "worker threads (0 = all cores)");
ABSL_FLAG(int, tiles, 1,
          "render each pass in this many strips of rows, one after another, writing -o after each so the frame "
          "fills in; the image stays bit-identical");
ABSL_FLAG(int, passes, 1,
          "render spp in this many passes, writing -o after each with the previous pass's estimated error "
          "(RMSE against the pass after it); the last image equals a one-pass render bit for bit");
ABSL_FLAG(std::string, stats, "", "write run statistics as JSON to this file");
ABSL_FLAG(std::string, mode, "accumulate", "recursion mode: accumulate or return");
ABSL_FLAG(int, nodes, 0,
          "slots (nodes) of the tree to spread the scene over; 0 = the default: 1 for render (one machine's "
          "cores are used best by one slot), 7 for tree");
ABSL_FLAG(std::string, capacity, "0",
          "tree: what a node holds before it balances: an element count, or bytes with a B/KiB/MiB/GiB "
          "suffix (0 = ceil(E/N) elements)");
ABSL_FLAG(std::string, coordinator, "",
          "render/status: HOST:PORT of a running treeray-coordinator; render uploads the scene and its meshes "
          "there instead of running the cluster in this process");
ABSL_FLAG(absl::Duration, wait_for_node, absl::ZeroDuration(),
          "render --coordinator: how long a frame that lost a node waits for a spare or for the node to return "
          "(0 = the coordinator's --wait-for-node, 30 s by default)");
ABSL_FLAG(int, edits, 0, "tree: random edits to apply first");
ABSL_FLAG(uint32_t, seed, 1, "tree: seed for --edits");
ABSL_FLAG(bool, json, false, "tree: print one JSON object");
ABSL_FLAG(bool, check, false,
          "status: also check every invariant of the tree the nodes hold (the interval rules on true hulls, "
          "stored summaries, each element once); exit 1 when one fails");

namespace treeray {
namespace {

// Exit codes: 2 for bad input (scene, flags), 1 for anything else.
constexpr int kExitBadInput = 2;
constexpr int kExitFailure = 1;

int Fail(const absl::Status& st) {
  std::fprintf(stderr, "treeray: error: %s\n", std::string(st.message()).c_str());
  const bool bad_input = st.code() == absl::StatusCode::kInvalidArgument ||
                         st.code() == absl::StatusCode::kNotFound ||
                         st.code() == absl::StatusCode::kOutOfRange;
  return bad_input ? kExitBadInput : kExitFailure;
}

absl::Status ApplyOverrides(Scene& scene) {
  auto check = [](const char* name, int v, int lo, int hi) -> absl::Status {
    if (v != 0 && (v < lo || v > hi))
      return absl::InvalidArgumentError(absl::StrCat("--", name, ": ", v, " out of range ", lo, "..", hi));
    return absl::OkStatus();
  };
  const int w = absl::GetFlag(FLAGS_width), h = absl::GetFlag(FLAGS_height), spp = absl::GetFlag(FLAGS_spp);
  if (auto st = check("width", w, 1, 16384); !st.ok()) return st;
  if (auto st = check("height", h, 1, 16384); !st.ok()) return st;
  if (auto st = check("spp", spp, 1, 65536); !st.ok()) return st;
  if (w) scene.image.width = w;
  if (h) scene.image.height = h;
  if (spp) scene.render.spp = spp;
  if (absl::GetFlag(FLAGS_threads) < 0) return absl::InvalidArgumentError("--threads: must be >= 0");
  return absl::OkStatus();
}

nlohmann::json StatsJson(const FrameResult& r, uint64_t degenerate_dropped, RecursionMode mode, double load_s,
                         double wall_s) {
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
  j["seconds"] = {{"wall", wall_s}, {"load", load_s}, {"setup", r.stats.setup_seconds},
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
  j["return_packets"] = t.returns;
  // Rays whose route search began in a private area below the root.
  j["private_area_starts"] = t.private_starts;
  j["peak_waiting"] = t.peak_waiting;
  j["peak_inbox_packets"] = t.peak_inbox;
  j["peak_queued_bytes"] = t.peak_queued_bytes;
  // Daemons: the sum of their processes' CPU in the frame; embedded: the
  // one process's (every slot measured it), see coordinator/frame_renderer.cc.
  j["cpu_seconds"] = r.stats.cpu_seconds;
  j["cpu_us_per_ray"] = 1e6 * r.stats.cpu_seconds / total_rays;
  nlohmann::json slots = nlohmann::json::array();
  for (size_t k = 0; k < r.stats.per_slot.size(); ++k) {
    const SlotCounters& s = r.stats.per_slot[k];
    slots.push_back({{"slot", k + 1}, {"visits", s.visits}, {"forwards", s.forwards}, {"returns", s.returns},
                     {"rays_started", s.trace.TotalRays()}, {"hits_shaded", s.trace.hits},
                     {"busy_seconds", s.busy_seconds}});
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
    links.push_back({{"from", i / n1}, {"to", i % n1}, {"ray_packets", l.ray_packets}, {"ray_bytes", l.ray_bytes},
                     {"return_packets", l.return_packets}, {"return_bytes", l.return_bytes}});
  }
  j["links"] = links;
  j["forwarded_rays"] = ray_packets;
  j["bytes_per_forwarded_ray"] = ray_packets ? static_cast<double>(ray_bytes) / ray_packets : 0.0;
  j["return_packets_sent"] = return_packets;
  j["bytes_per_return_packet"] = return_packets ? static_cast<double>(return_bytes) / return_packets : 0.0;
  j["mrays_per_second"] = r.stats.trace_seconds > 0 ? c.TotalRays() / r.stats.trace_seconds / 1e6 : 0;
  return j;
}

// "1000" is 1000 elements; "64MiB" is as many elements as fit in 64 MiB of
// a node's element records (sizeof(Element) bytes each).
absl::StatusOr<uint64_t> ParseCapacity(const std::string& text) {
  static const std::pair<const char*, uint64_t> kUnits[] = {{"GiB", 1ull << 30}, {"MiB", 1ull << 20},
                                                            {"KiB", 1ull << 10}, {"B", 1}};
  for (const auto& [suffix, scale] : kUnits) {
    if (!absl::EndsWith(text, suffix)) continue;
    uint64_t n = 0;
    if (!absl::SimpleAtoi(text.substr(0, text.size() - std::strlen(suffix)), &n) || n == 0)
      return absl::InvalidArgumentError(absl::StrCat("--capacity: '", text, "' is not a positive byte size"));
    return std::max<uint64_t>(1, n * scale / sizeof(Element));
  }
  uint64_t n = 0;
  if (!absl::SimpleAtoi(text, &n))
    return absl::InvalidArgumentError(absl::StrCat("--capacity: '", text, "' is not an element count or byte size"));
  return n;
}

// The coordinator of --coordinator, reached with the TLS and token flags.
absl::StatusOr<RemoteCluster> RemoteFromFlags() {
  RemoteCluster c;
  c.address = absl::GetFlag(FLAGS_coordinator);
  auto transport = TransportFromFlags(/*daemon=*/false);
  if (!transport.ok()) return transport.status();
  c.transport = *std::move(transport);
  auto token = TokenFromFlags("TREERAY_TOKEN");
  if (!token.ok()) return token.status();
  c.token = *std::move(token);
  return c;
}

int Report(const std::string& out, const FrameResult& result, uint64_t degenerate, RecursionMode mode,
           double load_s, double wall_s) {
  const TraceCounters& c = result.stats.counters;
  std::printf("treeray: %s %dx%d spp %d: %.3f s wall; rays primary %llu, shadow %llu, reflected %llu, "
              "refracted %llu; %.2f Mrays/s; %llu elements (%llu degenerate dropped); %d nodes\n",
              out.c_str(), result.image.width, result.image.height, result.stats.spp, wall_s,
              static_cast<unsigned long long>(c.rays[0]), static_cast<unsigned long long>(c.rays[1]),
              static_cast<unsigned long long>(c.rays[2]), static_cast<unsigned long long>(c.rays[3]),
              result.stats.trace_seconds > 0 ? c.TotalRays() / result.stats.trace_seconds / 1e6 : 0.0,
              static_cast<unsigned long long>(result.stats.elements), static_cast<unsigned long long>(degenerate),
              result.stats.nodes);
  const std::string stats_path = absl::GetFlag(FLAGS_stats);
  if (!stats_path.empty()) {
    std::ofstream f(stats_path);
    f << StatsJson(result, degenerate, mode, load_s, wall_s).dump(2) << "\n";
    if (!f) return Fail(absl::InternalError(absl::StrCat(stats_path, ": cannot write stats")));
  }
  return 0;
}

// `--passes`: after each pass the image so far goes to `out`, and the
// previous pass's estimated error (RMSE against this one) is printed.
std::function<void(const PassImage&)> PassWriter(const std::string& out) {
  auto previous = std::make_shared<std::optional<Image>>();
  return [out, previous](const PassImage& p) {
    std::string line = absl::StrFormat("treeray: pass %d/%d: %d of %d spp, %.2f s", p.pass, p.passes, p.samples, p.spp,
                                       p.seconds);
    if (previous->has_value()) {
      if (auto d = CompareImages(**previous, *p.image); d.ok())
        absl::StrAppend(&line, absl::StrFormat("; pass %d's estimated error: RMSE %.3g (PSNR %.1f dB)", p.pass - 1,
                                               d->rmse, d->psnr));
    }
    if (p.pass < p.passes) {  // the last is written as a one-pass frame is
      if (absl::Status st = WriteImage(*p.image, out); !st.ok())
        absl::StrAppend(&line, "; not written: ", st.message());
      else
        absl::StrAppend(&line, " -> ", out);
    }
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
    *previous = *p.image;
  };
}

absl::Status CheckPasses() {
  const int passes = absl::GetFlag(FLAGS_passes), tiles = absl::GetFlag(FLAGS_tiles);
  if (passes < 1 || passes > 65536) return absl::InvalidArgumentError(absl::StrCat("--passes: ", passes, " out of range 1..65536"));
  if (tiles < 1 || tiles > 65536) return absl::InvalidArgumentError(absl::StrCat("--tiles: ", tiles, " out of range 1..65536"));
  return absl::OkStatus();
}

// `--tiles`: after each tile the image so far goes to `out` (a pass's
// last tile is written by the pass's writer when there are passes).
std::function<void(const PassImage&)> TileWriter(const std::string& out) {
  return [out](const PassImage& p) {
    const bool last = p.tile == p.tiles && (p.pass == p.passes || p.passes > 1);
    std::string line = absl::StrFormat("treeray: tile %d/%d of pass %d/%d: pixels %u..%u, %.2f s", p.tile, p.tiles,
                                       p.pass, p.passes, p.first_pixel, p.first_pixel + p.pixel_count - 1, p.seconds);
    if (!last) {
      if (absl::Status st = WriteImage(*p.image, out); !st.ok()) absl::StrAppend(&line, "; not written: ", st.message());
      else absl::StrAppend(&line, " -> ", out);
    }
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
  };
}

// The scene and its meshes go to a running cluster; the image comes back.
int RunRemoteRender(const std::string& scene_path, const std::string& out, RecursionMode mode,
                    std::chrono::steady_clock::time_point t0) {
  FrameRequest request;
  auto check = [](const char* name, int v) -> absl::Status {
    if (v < 0 || v > 65536) return absl::InvalidArgumentError(absl::StrCat("--", name, ": ", v, " out of range"));
    return absl::OkStatus();
  };
  for (auto [name, v] : {std::pair<const char*, int>{"width", absl::GetFlag(FLAGS_width)},
                         {"height", absl::GetFlag(FLAGS_height)}, {"spp", absl::GetFlag(FLAGS_spp)}})
    if (auto st = check(name, v); !st.ok()) return Fail(st);
  request.width = absl::GetFlag(FLAGS_width);
  request.height = absl::GetFlag(FLAGS_height);
  request.spp = absl::GetFlag(FLAGS_spp);
  request.mode = mode;
  if (auto st = CheckPasses(); !st.ok()) return Fail(st);
  request.passes = absl::GetFlag(FLAGS_passes);
  if (request.passes > 1) request.on_pass = PassWriter(out);
  request.tiles = absl::GetFlag(FLAGS_tiles);
  if (request.tiles > 1) request.on_tile = TileWriter(out);
  request.wait_for_node = absl::GetFlag(FLAGS_wait_for_node);
  if (request.wait_for_node < absl::ZeroDuration() || request.wait_for_node > absl::Hours(24))
    return Fail(absl::InvalidArgumentError("--wait-for-node: must be 0..24h"));
  ProgressBar bar("rendering");
  request.event = [&bar](const std::string& e) { bar.Say("treeray: " + e); };
  auto cluster = RemoteFromFlags();
  if (!cluster.ok()) return Fail(cluster.status());
  auto remote = RenderRemote(*cluster, scene_path, request,
                             [&bar](uint64_t issued, uint64_t total, uint64_t rays) { bar.Update(issued, total, rays); });
  bar.Finish();
  if (!remote.ok()) return Fail(remote.status());
  if (auto st = WriteImage(remote->result.image, out); !st.ok()) return Fail(st);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Report(out, remote->result, remote->degenerate_dropped, mode, remote->upload_seconds, wall_s);
}

int RunStatus(const std::vector<char*>& args) {
  const std::string address = absl::GetFlag(FLAGS_coordinator);
  if (args.size() != 2 || address.empty()) {
    std::fprintf(stderr, "usage: treeray status --coordinator HOST:PORT\n");
    return kExitBadInput;
  }
  auto cluster = RemoteFromFlags();
  if (!cluster.ok()) return Fail(cluster.status());
  auto status = RemoteStatus(*cluster);
  if (!status.ok()) return Fail(status.status());
  std::printf("%s", StatusText(*status).c_str());
  for (const wire::SlotHealth& h : status->slots())
    if (h.health() != "ok") return kExitFailure;
  if (absl::GetFlag(FLAGS_check)) {
    auto tree = RemoteInspect(*cluster);
    if (!tree.ok()) return Fail(tree.status());
    const std::vector<wire::NodeStatus> slots(tree->slots().begin(), tree->slots().end());
    const absl::Status st = CheckTreeInvariants(slots, tree->elements());
    uint64_t edits = 0;
    for (const wire::NodeStatus& s : slots) edits += s.edits();
    std::printf("tree invariants: %s (%llu elements; %llu slot edits since placement)\n",
                st.ok() ? "ok" : std::string(st.message()).c_str(), static_cast<unsigned long long>(tree->elements()),
                static_cast<unsigned long long>(edits));
    if (!st.ok()) return kExitFailure;
  }
  return 0;
}

int RunHealth(const std::vector<char*>& args) {
  if (args.size() != 3) {
    std::fprintf(stderr, "usage: treeray health HOST:PORT\n");
    return kExitBadInput;
  }
  auto transport = TransportFromFlags(/*daemon=*/false);
  if (!transport.ok()) return Fail(transport.status());
  if (absl::Status st = CheckHealth(args[2], *transport); !st.ok()) {
    std::fprintf(stderr, "treeray: %s\n", std::string(st.message()).c_str());
    return kExitFailure;
  }
  std::printf("%s: serving\n", args[2]);
  return 0;
}

int RunRender(const std::vector<char*>& args) {
  const bool loaded = args.size() == 2 && !absl::GetFlag(FLAGS_coordinator).empty();
  if (args.size() != 3 && !loaded) {
    std::fprintf(stderr, "usage: treeray render SCENE.json -o OUT.png [flags]\n"
                         "       treeray render -o OUT.png --coordinator HOST:PORT   (what the cluster has loaded)\n");
    return kExitBadInput;
  }
  std::string out = absl::GetFlag(FLAGS_o);
  if (out.empty()) out = absl::GetFlag(FLAGS_output);
  if (out.empty()) return Fail(absl::InvalidArgumentError("-o OUT is required"));
  if (auto st = CheckOutputPath(out); !st.ok()) return Fail(st);
  // The image-file module loads while the scene does (PNG and PFM are
  // written without it).
  if (const std::string lower = absl::AsciiStrToLower(out);
      !absl::EndsWith(lower, ".pfm") && !absl::EndsWith(lower, ".png"))
    PreloadImageIo();
  auto mode = ParseRecursionMode(absl::GetFlag(FLAGS_mode));
  if (!mode.ok()) return Fail(mode.status());

  const auto t0 = std::chrono::steady_clock::now();
  if (!absl::GetFlag(FLAGS_coordinator).empty()) return RunRemoteRender(loaded ? "" : args[2], out, *mode, t0);
  auto scene = LoadSceneFile(args[2]);
  if (!scene.ok()) return Fail(scene.status());
  if (auto st = ApplyOverrides(*scene); !st.ok()) return Fail(st);
  const double load_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  ProgressBar bar("rendering");
  RenderOptions options;
  options.threads = absl::GetFlag(FLAGS_threads);
  options.mode = *mode;
  if (absl::GetFlag(FLAGS_nodes) < 0) return Fail(absl::InvalidArgumentError("--nodes: must be >= 1"));
  options.nodes = absl::GetFlag(FLAGS_nodes) > 0 ? absl::GetFlag(FLAGS_nodes) : 1;
  // Each slot is a node host with its own workers and in-process server;
  // the ray streams run on gRPC's callback threads, so slots cost no
  // thread per stream. Routes carry slots as 16-bit numbers.
  if (options.nodes > 4095)
    return Fail(absl::InvalidArgumentError("--nodes: at most 4095 in one process; run larger trees as daemons"));
  auto capacity = ParseCapacity(absl::GetFlag(FLAGS_capacity));
  if (!capacity.ok()) return Fail(capacity.status());
  options.capacity = *capacity;
  options.progress = [&bar](uint64_t done, uint64_t total) { bar.Update(done, total); };
  if (auto st = CheckPasses(); !st.ok()) return Fail(st);
  options.passes = absl::GetFlag(FLAGS_passes);
  if (options.passes > 1) options.on_pass = PassWriter(out);
  options.tiles = absl::GetFlag(FLAGS_tiles);
  if (options.tiles > 1) options.on_tile = TileWriter(out);
  auto result = RenderFrame(*scene, options);
  bar.Finish();
  if (!result.ok()) return Fail(result.status());
  if (auto st = WriteImage(result->image, out); !st.ok()) return Fail(st);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  return Report(out, *result, scene->DegenerateDropped(), *mode, load_s, wall_s);
}

absl::StatusOr<std::string> ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string EditLine(const std::string& what, const wire::EditSummary& s) {
  std::string line = absl::StrFormat(
      "treeray: %s: %u operations, %u objects changed; %llu elements out, %llu in; %llu passed between slots; "
      "%u slots rebuilt (%llu elements built); %llu elements; %.3f s",
      what, s.operations(), s.objects_changed(), static_cast<unsigned long long>(s.elements_removed()),
      static_cast<unsigned long long>(s.elements_inserted()), static_cast<unsigned long long>(s.transfers()),
      s.slots_rebuilt(), static_cast<unsigned long long>(s.elements_built()),
      static_cast<unsigned long long>(s.elements()), s.seconds());
  if (s.replaced()) absl::StrAppend(&line, "; placed again at the next frame: ", s.why_replaced());
  return line;
}

// Mesh files an edit's inserts name, read from the edit file's folder.
std::map<std::string, std::string> EditFiles(const std::string& edits_json, const std::string& base_dir) {
  std::map<std::string, std::string> files;
  auto meshes = EditMeshFiles(edits_json);
  if (meshes.ok())
    for (const std::string& m : *meshes) files[m] = (std::filesystem::path(base_dir) / m).string();
  return files;
}

std::string Folder(const std::string& path) {
  const std::string d = std::filesystem::path(path).parent_path().string();
  return d.empty() ? "." : d;
}

// The embedded cluster of --nodes with the scene at `scene_path` loaded
// (editable) and placed.
absl::StatusOr<std::unique_ptr<EmbeddedCluster>> EmbeddedWithScene(const std::string& scene_path, RecursionMode mode) {
  auto scene = LoadSceneFile(scene_path);
  if (!scene.ok()) return scene.status();
  // Checked here; given with each frame (an edit file's scene keeps its own).
  Scene checked;
  if (auto st = ApplyOverrides(checked); !st.ok()) return st;
  RenderOptions options;
  options.threads = absl::GetFlag(FLAGS_threads);
  options.mode = mode;
  if (absl::GetFlag(FLAGS_nodes) < 0 || absl::GetFlag(FLAGS_nodes) > 4095)
    return absl::InvalidArgumentError("--nodes: must be 1..4095");
  options.nodes = absl::GetFlag(FLAGS_nodes) > 0 ? absl::GetFlag(FLAGS_nodes) : 1;
  auto capacity = ParseCapacity(absl::GetFlag(FLAGS_capacity));
  if (!capacity.ok()) return capacity.status();
  options.capacity = *capacity;
  auto cluster = EmbeddedCluster::Start(options);
  if (!cluster.ok()) return cluster.status();
  const std::string dir = Folder(scene_path);
  wire::SceneInfo info;
  info.set_elements(scene->elements.size());
  info.set_degenerate_dropped(scene->DegenerateDropped());
  (*cluster)->coordinator().LoadScene(
      SceneSource::FromSceneFile(*std::move(scene), scene_path,
                                 [dir](const std::string& f) { return (std::filesystem::path(dir) / f).string(); }),
      0, info);
  if (absl::Status st = (*cluster)->coordinator().Place(); !st.ok()) return st;
  return cluster;
}

// The frame flags (--width, --height, --spp) for a frame of what is loaded.
FrameRequest FrameFlags(RecursionMode mode) {
  FrameRequest request;
  request.width = absl::GetFlag(FLAGS_width);
  request.height = absl::GetFlag(FLAGS_height);
  request.spp = absl::GetFlag(FLAGS_spp);
  request.mode = mode;
  return request;
}

// `treeray edit --coordinator H:P EDITS.json...`: each edit file to the
// loaded scene, in order. `treeray edit SCENE EDITS.json... -o OUT`: the
// same in this process (placed first), then a render.
int RunEdit(const std::vector<char*>& args) {
  const bool remote = !absl::GetFlag(FLAGS_coordinator).empty();
  std::string out = absl::GetFlag(FLAGS_o);
  if (out.empty()) out = absl::GetFlag(FLAGS_output);
  if ((remote && args.size() < 3) || (!remote && (args.size() < 4 || out.empty()))) {
    std::fprintf(stderr, "usage: treeray edit --coordinator HOST:PORT EDITS.json...\n"
                         "       treeray edit SCENE.json EDITS.json... -o OUT.png [--nodes N]\n");
    return kExitBadInput;
  }
  if (remote) {
    auto cluster = RemoteFromFlags();
    if (!cluster.ok()) return Fail(cluster.status());
    for (size_t i = 2; i < args.size(); ++i) {
      auto text = ReadText(args[i]);
      if (!text.ok()) return Fail(text.status());
      auto summary = EditRemote(*cluster, *text, Folder(args[i]));
      if (!summary.ok()) return Fail(summary.status());
      std::printf("%s\n", EditLine(args[i], *summary).c_str());
    }
    return 0;
  }
  if (auto st = CheckOutputPath(out); !st.ok()) return Fail(st);
  auto mode = ParseRecursionMode(absl::GetFlag(FLAGS_mode));
  if (!mode.ok()) return Fail(mode.status());
  const auto t0 = std::chrono::steady_clock::now();
  auto cluster = EmbeddedWithScene(args[2], *mode);
  if (!cluster.ok()) return Fail(cluster.status());
  for (size_t i = 3; i < args.size(); ++i) {
    auto text = ReadText(args[i]);
    if (!text.ok()) return Fail(text.status());
    auto summary = (*cluster)->coordinator().Edit(*text, EditFiles(*text, Folder(args[i])));
    if (!summary.ok()) return Fail(summary.status());
    std::printf("%s\n", EditLine(args[i], *summary).c_str());
  }
  auto result = (*cluster)->Render(FrameFlags(*mode));
  if (!result.ok()) return Fail(result.status());
  if (auto st = WriteImage(result->image, out); !st.ok()) return Fail(st);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return Report(out, *result, 0, *mode, 0, wall_s);
}

// "frame%04d.png" with frame k: one %d (a width and zero flag allowed),
// %% for a percent sign.
absl::StatusOr<std::string> FramePath(const std::string& pattern, int k) {
  std::string out;
  int conversions = 0;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '%') {
      out += pattern[i];
      continue;
    }
    if (i + 1 < pattern.size() && pattern[i + 1] == '%') {
      out += '%';
      ++i;
      continue;
    }
    size_t j = i + 1;
    const bool zero = j < pattern.size() && pattern[j] == '0';
    if (zero) ++j;
    int width = 0;
    while (j < pattern.size() && absl::ascii_isdigit(pattern[j]) && width < 100) width = width * 10 + (pattern[j++] - '0');
    if (j >= pattern.size() || pattern[j] != 'd')
      return absl::InvalidArgumentError(absl::StrCat("-o ", pattern, ": expected one %d (such as %04d) for the frame"));
    std::string num = absl::StrCat(k);
    while (static_cast<int>(num.size()) < width) num.insert(num.begin(), zero ? '0' : ' ');
    out += num;
    ++conversions;
    i = j;
  }
  if (conversions != 1)
    return absl::InvalidArgumentError(absl::StrCat("-o ", pattern, ": expected exactly one %d for the frame number"));
  return out;
}

// `treeray animate SCENE ANIM.json -o frame%04d.png`: each frame rendered
// after its edits (common/animation.h), with no placement between frames.
int RunAnimate(const std::vector<char*>& args) {
  std::string out = absl::GetFlag(FLAGS_o);
  if (out.empty()) out = absl::GetFlag(FLAGS_output);
  if (args.size() != 4 || out.empty()) {
    std::fprintf(stderr, "usage: treeray animate SCENE.json ANIM.json -o frame%%04d.png [--coordinator HOST:PORT | --nodes N]\n");
    return kExitBadInput;
  }
  auto anim_text = ReadText(args[3]);
  if (!anim_text.ok()) return Fail(anim_text.status());
  auto anim = ParseAnimation(*anim_text);
  if (!anim.ok()) return Fail(absl::InvalidArgumentError(absl::StrCat(args[3], ": ", anim.status().message())));
  for (int k : {0, anim->frames - 1}) {
    auto path = FramePath(out, k);
    if (!path.ok()) return Fail(path.status());
    if (auto st = CheckOutputPath(*path); !st.ok()) return Fail(st);
  }
  auto scene_text = ReadText(args[2]);
  if (!scene_text.ok()) return Fail(scene_text.status());
  const nlohmann::json scene_json = nlohmann::json::parse(*scene_text, nullptr, false);
  const std::string camera =
      scene_json.is_object() && scene_json.contains("camera") ? scene_json["camera"].dump() : std::string("{}");
  auto mode = ParseRecursionMode(absl::GetFlag(FLAGS_mode));
  if (!mode.ok()) return Fail(mode.status());
  const bool remote = !absl::GetFlag(FLAGS_coordinator).empty();
  std::unique_ptr<EmbeddedCluster> embedded;
  RemoteCluster cluster;
  if (remote) {
    auto c = RemoteFromFlags();
    if (!c.ok()) return Fail(c.status());
    cluster = *std::move(c);
    auto info = UploadRemote(cluster, args[2]);
    if (!info.ok()) return Fail(info.status());
  } else {
    auto c = EmbeddedWithScene(args[2], *mode);
    if (!c.ok()) return Fail(c.status());
    embedded = *std::move(c);
  }
  nlohmann::json stats = nlohmann::json::array();
  for (int k = 0; k < anim->frames; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::string edits = FrameEdits(*anim, k, camera);
    auto summary = remote ? EditRemote(cluster, edits, Folder(args[3]))
                          : embedded->coordinator().Edit(edits, EditFiles(edits, Folder(args[3])));
    if (!summary.ok()) return Fail(summary.status());
    const auto t1 = std::chrono::steady_clock::now();
    absl::StatusOr<FrameResult> result;
    if (remote) {
      auto r = RenderRemote(cluster, "", FrameFlags(*mode), nullptr);
      if (r.ok()) result = std::move(r->result);
      else result = r.status();
    } else {
      result = embedded->Render(FrameFlags(*mode));
    }
    if (!result.ok()) return Fail(result.status());
    const std::string path = *FramePath(out, k);
    if (auto st = WriteImage(result->image, path); !st.ok()) return Fail(st);
    const double edit_s = std::chrono::duration<double>(t1 - t0).count();
    const double frame_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    std::printf("treeray: frame %d -> %s: edit %.3f s (%llu elements out, %llu in, %llu passed, %u slots rebuilt%s), "
                "frame %.3f s (setup %.3f s)\n",
                k, path.c_str(), edit_s, static_cast<unsigned long long>(summary->elements_removed()),
                static_cast<unsigned long long>(summary->elements_inserted()),
                static_cast<unsigned long long>(summary->transfers()), summary->slots_rebuilt(),
                summary->replaced() ? "; placed again" : "", frame_s, result->stats.setup_seconds);
    stats.push_back({{"frame", k}, {"output", path}, {"edit_seconds", edit_s}, {"frame_seconds", frame_s},
                     {"setup_seconds", result->stats.setup_seconds}, {"trace_seconds", result->stats.trace_seconds},
                     {"elements_removed", summary->elements_removed()}, {"elements_inserted", summary->elements_inserted()},
                     {"transfers", summary->transfers()}, {"slots_rebuilt", summary->slots_rebuilt()},
                     {"elements_built", summary->elements_built()}, {"replaced", summary->replaced()}});
  }
  const std::string stats_path = absl::GetFlag(FLAGS_stats);
  if (!stats_path.empty()) {
    std::ofstream f(stats_path);
    f << stats.dump(2) << "\n";
    if (!f) return Fail(absl::InternalError(absl::StrCat(stats_path, ": cannot write stats")));
  }
  return 0;
}

int RunTree(const std::vector<char*>& args) {
  if (args.size() != 3) {
    std::fprintf(stderr, "usage: treeray tree SCENE.json --nodes N [--capacity K] [--edits M --seed S] [--json]\n");
    return kExitBadInput;
  }
  if (absl::GetFlag(FLAGS_nodes) < 0) return Fail(absl::InvalidArgumentError("--nodes: must be >= 1"));
  const int nodes = absl::GetFlag(FLAGS_nodes) > 0 ? absl::GetFlag(FLAGS_nodes) : 7;
  auto capacity = ParseCapacity(absl::GetFlag(FLAGS_capacity));
  if (!capacity.ok()) return Fail(capacity.status());
  const int edits = absl::GetFlag(FLAGS_edits);
  if (nodes < 1 || nodes > 1 << 20) return Fail(absl::InvalidArgumentError("--nodes: must be 1..1048576"));
  if (edits < 0) return Fail(absl::InvalidArgumentError("--edits: must be >= 0"));
  auto scene = LoadSceneFile(args[2]);
  if (!scene.ok()) return Fail(scene.status());
  SceneTree tree(*scene, static_cast<Slot>(nodes), *capacity);
  uint64_t transfers = 0;
  if (edits > 0) {
    auto moved = tree.RandomEdits(edits, absl::GetFlag(FLAGS_seed));
    if (!moved.ok()) return Fail(moved.status());
    transfers = *moved;
  }
  const absl::Status invariants = tree.tree().CheckInvariants();
  const nlohmann::json report = TreeReportJson(tree, invariants, transfers, edits);
  if (absl::GetFlag(FLAGS_json)) {
    std::printf("%s\n", report.dump(2).c_str());
  } else {
    std::printf("%s", TreeReportText(report).c_str());
  }
  return invariants.ok() ? 0 : 1;
}

}  // namespace
}  // namespace treeray

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("treeray render SCENE.json -o OUT.png [--width W] [--height H] [--spp N] "
                               "[--threads T] [--stats FILE.json] [--mode accumulate|return] [--nodes N] [--capacity K] "
                               "[--coordinator HOST:PORT]\n"
                               "       treeray render -o OUT.png --coordinator HOST:PORT   (the loaded scene, as edited)\n"
                               "       treeray edit --coordinator HOST:PORT EDITS.json...\n"
                               "       treeray edit SCENE.json EDITS.json... -o OUT.png [--nodes N]\n"
                               "       treeray animate SCENE.json ANIM.json -o frame%04d.png [--coordinator HOST:PORT | --nodes N]\n"
                               "       treeray status --coordinator HOST:PORT [--check]\n"
                               "       treeray health HOST:PORT\n"
                               "       treeray tree SCENE.json --nodes N [--capacity K] [--edits M --seed S] [--json]");
  // Debian's Abseil checks every Mutex acquisition for lock-order cycles
  // (GraphCycles), which costs more than the tracing it guards; the tests
  // keep it on.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  std::vector<std::string> flag_names;
  treeray::AcceptDashedFlagNames(argc, argv, flag_names);
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  if (args.size() < 2) {
    std::fprintf(stderr, "usage: treeray render SCENE.json -o OUT.png [flags]\n");
    return 2;
  }
  const std::string cmd = args[1];
  if (cmd == "render") {
    const int code = treeray::RunRender(args);
    treeray::AwaitImageIo();
    return code;
  }
  if (cmd == "tree") return treeray::RunTree(args);
  if (cmd == "edit") {
    const int code = treeray::RunEdit(args);
    treeray::AwaitImageIo();
    return code;
  }
  if (cmd == "animate") {
    const int code = treeray::RunAnimate(args);
    treeray::AwaitImageIo();
    return code;
  }
  if (cmd == "status") return treeray::RunStatus(args);
  if (cmd == "health") return treeray::RunHealth(args);
  std::fprintf(stderr, "treeray: unknown command '%s' (expected: render, edit, animate, tree, status or health)\n",
               cmd.c_str());
  return 2;
}
