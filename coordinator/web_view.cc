#include "coordinator/web_view.h"

#include <nlohmann/json.hpp>

#include "common/metrics_text.h"
#include "common/ray.h"

namespace treeray {

namespace {

// The page: polls /api/tree once a second, draws the tree as SVG (slot k
// at depth floor(log2 k)), lists the links, and reloads the frame image
// when its version changes.
constexpr const char* kPage = R"HTML(<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>treeray: tree of processors</title>
<style>
body { font: 13px/1.35 sans-serif; margin: 16px; color: #222; background: #fafafa; }
h1 { font-size: 18px; margin: 0 0 8px; } h2 { font-size: 14px; margin: 16px 0 6px; }
#summary { color: #555; margin-bottom: 8px; }
.slot rect { stroke: #333; stroke-width: 1; rx: 4; }
.slot text { font-size: 11px; fill: #111; }
.slot rect.cpu { fill: #c0392b; stroke: none; }
.edge { stroke: #999; }
table { border-collapse: collapse; } td, th { padding: 2px 8px; border-bottom: 1px solid #ddd; text-align: right; }
#frame { image-rendering: pixelated; border: 1px solid #ccc; width: 400px; }
.wrap { display: flex; gap: 24px; flex-wrap: wrap; align-items: flex-start; }
</style></head>
<body>
<h1>treeray: the tree of processors</h1>
<div id="summary">loading…</div>
<div class="wrap">
<div><svg id="tree" width="960" height="120" xmlns="http://www.w3.org/2000/svg"></svg></div>
<div><h2>Frame <span id="pass"></span></h2><img id="frame" alt="the latest frame"></div>
</div>
<h2>Links of the last frame</h2>
<table id="links"><thead><tr><th>from</th><th>to</th><th>rays/s</th><th>bytes/s</th><th>rays</th><th>bytes</th></tr></thead><tbody></tbody></table>
<script>
"use strict";
const NS = "http://www.w3.org/2000/svg";
let shownVersion = -1;
function el(name, attrs, text) {
  const e = document.createElementNS(NS, name);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function color(s) {
  if (s.health !== "ok") return "#f4b0b0";
  const f = Math.min(1, s.fill);
  return `hsl(${210 - 150 * f}, 70%, ${88 - 25 * f}%)`;
}
function draw(t) {
  const n = t.slots.length, depth = Math.max(1, Math.floor(Math.log2(Math.max(1, n))) + 1);
  const W = Math.max(960, Math.pow(2, depth - 1) * 130), H = depth * 90 + 20, bw = 118, bh = 70;
  const svg = document.getElementById("tree");
  svg.setAttribute("width", W); svg.setAttribute("height", H);
  while (svg.firstChild) svg.removeChild(svg.firstChild);
  const pos = k => { const d = Math.floor(Math.log2(k)), i = k - Math.pow(2, d), per = W / Math.pow(2, d);
                     return [per * (i + 0.5), 10 + d * 90]; };
  for (const s of t.slots) if (s.slot > 1) {
    const [x, y] = pos(s.slot), [px, py] = pos(Math.floor(s.slot / 2));
    svg.appendChild(el("line", {class: "edge", x1: px, y1: py + bh, x2: x, y2: y}));
  }
  for (const s of t.slots) {
    const [x, y] = pos(s.slot);
    const g = el("g", {class: "slot", id: "slot-" + s.slot, "data-health": s.health});
    g.appendChild(el("rect", {x: x - bw / 2, y: y, width: bw, height: bh, fill: color(s)}));
    const cpu = s.cpu_share >= 0 ? `, cpu ${(100 * s.cpu_share).toFixed(0)} %` : "";
    const lines = [`slot ${s.slot}  ${s.code || "root"}`, s.address || "(missing)",
                   `${s.elements.toLocaleString()} elements`, `fill ${s.fill.toFixed(2)}${cpu}`, s.health];
    // The slot's share of the last frame's CPU, as a bar along its foot.
    if (s.cpu_share >= 0)
      g.appendChild(el("rect", {class: "cpu", x: x - bw / 2, y: y + bh - 4, width: bw * s.cpu_share, height: 4}));
    lines.forEach((l, i) => g.appendChild(el("text", {x: x - bw / 2 + 6, y: y + 14 + 13 * i}, l)));
    g.appendChild(el("title", {}, `${s.resident_mb.toFixed(0)} MB resident, ${s.rays_handled} packets handled`));
    svg.appendChild(g);
  }
  document.getElementById("summary").textContent =
    `${t.registered} of ${t.slot_count} slots registered; scene ${t.scene_loaded ? "loaded" : "not loaded"} ` +
    `(${t.elements.toLocaleString()} elements); ${t.frames} frames, ${t.edits} edits` +
    (t.modelled_speedup ? `; last frame's modelled speedup ${t.modelled_speedup.toFixed(2)}` : "");
  const body = document.querySelector("#links tbody");
  while (body.firstChild) body.removeChild(body.firstChild);
  for (const l of t.links) {
    const tr = document.createElement("tr");
    tr.className = "link";
    for (const v of [l.from, l.to, Math.round(l.rays_per_s).toLocaleString(), Math.round(l.bytes_per_s).toLocaleString(),
                     l.rays.toLocaleString(), l.bytes.toLocaleString()]) {
      const td = document.createElement("td"); td.textContent = v; tr.appendChild(td);
    }
    body.appendChild(tr);
  }
  if (t.image_version !== shownVersion && t.image_version > 0) {
    shownVersion = t.image_version;
    document.getElementById("frame").src = "/frame.bmp?v=" + t.image_version;
    document.getElementById("pass").textContent = t.passes > 1 ? `(pass ${t.pass} of ${t.passes})` : "";
  }
}
async function poll() {
  try {
    const r = await fetch("/api/tree", {cache: "no-store"});
    if (r.ok) draw(await r.json());
  } catch (e) { document.getElementById("summary").textContent = "coordinator unreachable: " + e; }
  setTimeout(poll, 1000);
}
poll();
</script>
</body></html>
)HTML";

std::string Code(const wire::SlotHealth& s) { return s.code(); }

}  // namespace

std::string TreeJson(const wire::ClusterStatus& status, const Activity& activity) {
  nlohmann::json j;
  j["slot_count"] = status.slot_count();
  j["registered"] = status.registered();
  j["scene_loaded"] = status.scene_loaded();
  j["elements"] = status.elements();
  j["frames"] = activity.frames.count;
  j["edits"] = activity.edits.count;
  j["image_version"] = activity.image_version;
  j["pass"] = activity.pass;
  j["passes"] = activity.passes;
  // Each slot's share of the slots' CPU in the last frame (-1: none).
  std::vector<double> cpu_share(status.slots_size(), -1.0);
  if (activity.last) {
    const double sum = SlotCpuSum(*activity.last);
    for (size_t k = 0; k < cpu_share.size() && k < activity.last->per_slot.size() && sum > 0; ++k)
      cpu_share[k] = activity.last->per_slot[k].slot_cpu_seconds / sum;
    j["modelled_speedup"] = ModelledSpeedup(*activity.last);
  }
  nlohmann::json slots = nlohmann::json::array();
  for (const wire::SlotHealth& s : status.slots())
    slots.push_back(
        {{"slot", s.slot()},
         {"cpu_share",
          s.slot() >= 1 && s.slot() <= cpu_share.size() ? cpu_share[s.slot() - 1] : -1.0},
         {"code", Code(s)},
         {"address", s.address()},
         {"elements", s.elements()},
         {"fill", s.fill()},
         {"health", s.health()},
         {"rays_handled", s.rays_handled()},
         {"resident_mb", static_cast<double>(s.resident_bytes()) / 1048576.0},
         {"texture_bytes", s.texture_bytes()}});
  j["slots"] = std::move(slots);
  nlohmann::json links = nlohmann::json::array();
  if (activity.last) {
    const FrameStats& f = *activity.last;
    const size_t n = static_cast<size_t>(f.nodes);
    const double t = f.trace_seconds > 0 ? f.trace_seconds : 1;
    for (size_t i = 0; i < f.links.size(); ++i) {
      const LinkTraffic& l = f.links[i];
      if (l.Empty()) continue;
      const uint64_t rays = l.ray_packets, bytes = l.ray_bytes + l.return_bytes;
      links.push_back({{"from", i / (n + 1)},
                       {"to", i % (n + 1)},
                       {"rays", rays},
                       {"bytes", bytes},
                       {"rays_per_s", static_cast<double>(rays) / t},
                       {"bytes_per_s", static_cast<double>(bytes) / t}});
    }
  }
  j["links"] = std::move(links);
  return j.dump();
}

std::string CoordinatorMetrics(const wire::ClusterStatus& status, const Activity& a) {
  MetricsText m;
  m.Add("treeray_cluster_slots", "gauge", "Slots in the tree.", status.slot_count());
  m.Add("treeray_cluster_slots_registered", "gauge", "Slots with a registered node.",
        status.registered());
  m.Add("treeray_cluster_spares", "gauge", "Registered spare nodes.", status.spares_size());
  m.Add("treeray_scene_elements", "gauge", "Elements of the loaded scene.",
        static_cast<double>(status.elements()));
  for (const wire::SlotHealth& s : status.slots())
    m.Add("treeray_slot_elements", "gauge", "Elements each slot holds.",
          static_cast<double>(s.elements()),
          {{"slot", std::to_string(s.slot())}, {"code", s.code()}});
  for (const wire::SlotHealth& s : status.slots())
    m.Add("treeray_slot_fill_ratio", "gauge", "Elements over capacity, per slot.", s.fill(),
          {{"slot", std::to_string(s.slot())}});
  for (const wire::SlotHealth& s : status.slots())
    m.Add("treeray_slot_resident_bytes", "gauge", "Resident set of each slot's daemon.",
          static_cast<double>(s.resident_bytes()), {{"slot", std::to_string(s.slot())}});
  for (const wire::SlotHealth& s : status.slots())
    m.Add("treeray_slot_texture_bytes", "gauge",
          "Bytes of texture each slot holds: only what its elements use.",
          static_cast<double>(s.texture_bytes()), {{"slot", std::to_string(s.slot())}});
  for (const wire::SlotHealth& s : status.slots())
    m.Add("treeray_slot_up", "gauge", "1 when the slot's node answers and is healthy.",
          s.health() == "ok" ? 1 : 0, {{"slot", std::to_string(s.slot())}});
  m.Add("treeray_frames_total", "counter", "Frames rendered (each progressive frame once).",
        static_cast<double>(a.frames.count));
  m.Add("treeray_frame_seconds_total", "counter", "Seconds of frames, summed.", a.frames.seconds);
  m.Add("treeray_frame_trace_seconds_total", "counter", "Seconds of frames' tracing, summed.",
        a.trace_seconds);
  m.Add("treeray_placements_total", "counter", "Placements of the scene over the nodes.",
        static_cast<double>(a.placements.count));
  m.Add("treeray_placement_seconds_total", "counter", "Seconds of placements, summed.",
        a.placements.seconds);
  m.Add("treeray_edits_total", "counter", "Edit files applied or refused.",
        static_cast<double>(a.edits.count));
  m.Add("treeray_edit_seconds_total", "counter", "Seconds of edits, summed.", a.edits.seconds);
  for (const auto& [key, n] : a.errors)
    m.Add("treeray_errors_total", "counter",
          "Failed frames, placements and edits, by step and code.", static_cast<double>(n),
          {{"step", key.first}, {"code", key.second}});
  if (a.last) {
    const FrameStats& f = *a.last;
    m.Add("treeray_last_frame_seconds", "gauge", "The last frame's setup and trace seconds.",
          f.setup_seconds, {{"phase", "setup"}});
    m.Add("treeray_last_frame_seconds", "gauge", "The last frame's setup and trace seconds.",
          f.trace_seconds, {{"phase", "trace"}});
    for (int t = 0; t < kRayTypeCount; ++t)
      m.Add("treeray_last_frame_rays", "gauge", "Rays the last frame traced, by type.",
            static_cast<double>(f.counters.rays[t]),
            {{"type", RayTypeName(static_cast<RayType>(t))}});
    for (size_t k = 0; k < f.per_slot.size(); ++k)
      m.Add("treeray_last_frame_inbox_peak_packets", "gauge",
            "Most packets in a slot's inbox at once, last frame.",
            static_cast<double>(f.per_slot[k].peak_inbox), {{"slot", std::to_string(k + 1)}});
    for (size_t k = 0; k < f.per_slot.size(); ++k)
      m.Add("treeray_last_frame_slot_cpu_seconds", "gauge",
            "Thread CPU seconds of each slot's workers and ray streams, last frame.",
            f.per_slot[k].slot_cpu_seconds, {{"slot", std::to_string(k + 1)}});
    m.Add("treeray_last_frame_modelled_speedup", "gauge",
          "The slots' CPU summed over the busiest slot's, last frame: the speedup one slot per "
          "machine would give.",
          ModelledSpeedup(f));
  }
  return m.text();
}

std::string EncodeBmp(const Image& image) {
  const uint32_t w = static_cast<uint32_t>(image.width), h = static_cast<uint32_t>(image.height);
  const uint32_t row = (3 * w + 3) / 4 * 4, size = 54 + row * h;
  std::string out(size, '\0');
  auto put32 = [&out](size_t at, uint32_t v) {
    for (int i = 0; i < 4; ++i) out[at + i] = static_cast<char>((v >> (8 * i)) & 0xFF);
  };
  out[0] = 'B', out[1] = 'M';
  put32(2, size);
  put32(10, 54);
  put32(14, 40);
  put32(18, w);
  put32(22, h);
  out[26] = 1;
  out[28] = 24;
  put32(34, row * h);
  for (uint32_t y = 0; y < h; ++y)
    for (uint32_t x = 0; x < w; ++x) {
      const Vec3& p = image.pixels[static_cast<size_t>(h - 1 - y) * w + x];  // rows bottom up
      const size_t at = 54 + static_cast<size_t>(y) * row + 3 * x;
      out[at] = static_cast<char>(EncodeSrgb8(p.z));  // BGR
      out[at + 1] = static_cast<char>(EncodeSrgb8(p.y));
      out[at + 2] = static_cast<char>(EncodeSrgb8(p.x));
    }
  return out;
}

absl::StatusOr<std::unique_ptr<HttpServer>> StartWebView(const std::string& address, Coordinator* c,
                                                         std::string token) {
  // The cluster's status asks every node: at most once a second, however
  // many pages and scrapers poll.
  struct StatusCache {
    absl::Mutex mu;
    wire::ClusterStatus status ABSL_GUARDED_BY(mu);
    absl::Time at ABSL_GUARDED_BY(mu) = absl::InfinitePast();
  };
  auto cache = std::make_shared<StatusCache>();
  auto status = [c, cache] {
    absl::MutexLock lock(&cache->mu);
    if (absl::Now() - cache->at > absl::Seconds(1)) {
      cache->status = c->Status();
      cache->at = absl::Now();
    }
    return cache->status;
  };
  std::map<std::string, HttpServer::Handler> routes;
  routes["/"] = [](const std::string&) {
    return HttpResponse{200, "text/html; charset=utf-8", kPage};
  };
  routes["/api/tree"] = [c, status](const std::string&) {
    return HttpResponse{200, "application/json", TreeJson(status(), c->activity())};
  };
  routes["/frame.bmp"] = [c](const std::string&) {
    const Activity a = c->activity();
    if (!a.image) return HttpResponse{404, "text/plain; charset=utf-8", "no frame yet\n"};
    return HttpResponse{200, "image/bmp", EncodeBmp(*a.image)};
  };
  routes["/metrics"] = [c, status](const std::string&) {
    return HttpResponse{200, MetricsText::kContentType,
                        CoordinatorMetrics(status(), c->activity())};
  };
  return HttpServer::Start(address, std::move(routes), std::move(token));
}

}  // namespace treeray
