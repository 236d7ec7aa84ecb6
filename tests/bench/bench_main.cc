// treeray_bench: the core issue's benchmarks, each measured in one run so
// that its ratios compare like with like. Not a test; never run by CTest.
//   treeray_bench error-time SCENE OUT.csv [--spps 1,2,...] [--ref 256]
//   treeray_bench embree-raw SCENE OUT.csv [--repeat R]
//   treeray_bench frame-raw SCENE OUT.csv [--threads T] [--repeat R] [--image RAW.pfm] [--width W
//   --height H] [--raw_compact 0|1] [--raw_filter 0|1]
//   treeray_bench export-pov SCENE OUT.pov
//   treeray_bench compare A.png B.png
//   treeray_bench tree CSV_PREFIX [--elements N] [SCENE...]
//   treeray_bench routing SCENE OUT.csv [--nodes 7,63,255,1023]
#include <embree3/rtcore.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "common/camera.h"
#include "common/image.h"
#include "common/interval_tree.h"
#include "common/mesh_loader.h"
#include "common/scene_loader.h"
#include "common/scene_tree.h"
#include "coordinator/embedded_cluster.h"
#include "node/routing.h"
#include "node/slot_geometry.h"
#include "tests/bench/model_load.h"
#include "tests/bench/raw_frame.h"

namespace treeray {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

int Die(const absl::Status& st) {
  std::fprintf(stderr, "treeray_bench: %s\n", std::string(st.message()).c_str());
  return 1;
}

// Error against run time: spp 1..64 against an spp-`ref` render.
int ErrorTime(const std::string& scene_path, const std::string& csv, std::vector<int> spps,
              int ref) {
  auto scene = LoadSceneFile(scene_path);
  if (!scene.ok()) return Die(scene.status());
  auto render = [&](int spp) {
    Scene s = *scene;
    s.render.spp = spp;
    const auto t = Clock::now();
    auto r = RenderFrame(s, RenderOptions{});
    return std::make_pair(std::move(r), Since(t));
  };
  auto [reference, ref_s] = render(ref);
  if (!reference.ok()) return Die(reference.status());
  std::ofstream out(csv);
  // rmse/psnr on the displayed range [0,1]; rmse_linear unclamped.
  out << "scene,spp,seconds,rmse,psnr_db,rmse_linear,rays,ref_spp,ref_seconds\n";
  for (int spp : spps) {
    auto [r, s] = render(spp);
    if (!r.ok()) return Die(r.status());
    auto d = CompareImagesClamped(r->image, reference->image);
    auto lin = CompareImages(r->image, reference->image);
    out << absl::StrFormat("%s,%d,%.4f,%.6g,%.3f,%.6g,%d,%d,%.3f\n", scene_path, spp, s, d->rmse,
                           d->psnr, lin->rmse, r->stats.counters.TotalRays(), ref, ref_s);
    std::printf("%s spp %d: %.3f s, RMSE %.5f, PSNR %.2f dB\n", scene_path.c_str(), spp, s, d->rmse,
                d->psnr);
  }
  return 0;
}

// Intersection throughput: the same primary and shadow rays through the
// node's intersection layer and through raw Embree rtcIntersect1 /
// rtcOccluded1 on a scene of the same triangles, single thread, one run.
int EmbreeRaw(const std::string& scene_path, const std::string& csv, int repeat) {
  auto loaded = LoadSceneFile(scene_path);
  if (!loaded.ok()) return Die(loaded.status());
  Scene scene = *loaded;
  Recenter(scene, scene.camera.position);
  for (const Element& e : scene.elements)
    if (e.kind != ElementKind::kTriangle)
      return Die(absl::InvalidArgumentError("embree-raw needs a triangles-only scene"));
  auto device = EmbreeDevice::Create();
  if (!device.ok()) return Die(device.status());
  ShadingContext shading{&scene.materials, &scene.lights, scene.render};
  auto proc =
      SlotGeometry::Create(*device, std::make_shared<const ElementStore>(scene.elements), shading);
  if (!proc.ok()) return Die(proc.status());
  const SlotIntersector& ours = (*proc)->intersector();

  // Rays from a real render: primary rays, and the shadow rays their hits spawn.
  const Camera cam(scene.camera, scene.image);
  std::vector<RaySegment> primary, shadow;
  std::vector<RayWork> spawned;
  for (int y = 0; y < scene.image.height; ++y)
    for (int x = 0; x < scene.image.width; ++x) {
      RayWork r;
      r.pixel = y * scene.image.width + x;
      r.origin = cam.position();
      r.dir = cam.Direction(x + 0.5, y + 0.5);
      primary.push_back({r.origin, r.dir});
      Hit h = ours.Nearest(primary.back());
      if (!h.valid()) continue;
      spawned.clear();
      Shade(shading, r, scene.elements[h.element], h.element, h.t, spawned);
      for (const RayWork& s : spawned)
        if (s.type == RayType::kShadow) shadow.push_back(SegmentOf(s));
    }

  // The raw scene: the same float triangles, robust, no filter.
  RTCScene raw = rtcNewScene((*device)->get());
  rtcSetSceneFlags(raw, RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(raw, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry g = rtcNewGeometry((*device)->get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  const size_t n = scene.elements.size();
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), 3 * n));
  auto* ix = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), n));
  for (size_t i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) {
      for (int a = 0; a < 3; ++a)
        v[9 * i + 3 * k + a] = static_cast<float>(scene.elements[i].v[k][a]);
      ix[3 * i + k] = static_cast<unsigned>(3 * i + k);
    }
  rtcCommitGeometry(g);
  rtcAttachGeometry(raw, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(raw);

  uint64_t sink = 0;
  double ours_p = 0, raw_p = 0, ours_s = 0, raw_s = 0;
  // Interleave the two so that machine noise hits both alike.
  for (int rep = 0; rep < repeat; ++rep) {
    auto t = Clock::now();
    for (const RaySegment& q : primary) sink += ours.Nearest(q).element;
    ours_p += Since(t);
    t = Clock::now();
    for (const RaySegment& q : primary) {
      RTCIntersectContext ctx;
      rtcInitIntersectContext(&ctx);
      RTCRayHit rh;
      ElementIntersector::FillRtcRay(q, rh.ray);
      rh.ray.tfar = std::isinf(q.tmax) ? INFINITY : static_cast<float>(q.tmax);
      rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
      rtcIntersect1(raw, &ctx, &rh);
      sink += rh.hit.primID;
    }
    raw_p += Since(t);
    t = Clock::now();
    for (const RaySegment& q : shadow) sink += ours.Occluded(q);
    ours_s += Since(t);
    t = Clock::now();
    for (const RaySegment& q : shadow) {
      RTCIntersectContext ctx;
      rtcInitIntersectContext(&ctx);
      RTCRay r;
      ElementIntersector::FillRtcRay(q, r);
      r.tfar = std::isinf(q.tmax) ? INFINITY : static_cast<float>(q.tmax);
      rtcOccluded1(raw, &ctx, &r);
      sink += r.tfar < 0;
    }
    raw_s += Since(t);
  }
  rtcReleaseScene(raw);
  const double np = static_cast<double>(primary.size()) * repeat,
               ns = static_cast<double>(shadow.size()) * repeat;
  std::ofstream out(csv);
  out << "scene,kind,rays,treeray_mrays_s,raw_embree_mrays_s,ratio\n";
  out << absl::StrFormat("%s,primary,%d,%.3f,%.3f,%.3f\n", scene_path, primary.size(),
                         np / ours_p / 1e6, np / raw_p / 1e6, raw_p / ours_p);
  out << absl::StrFormat("%s,shadow,%d,%.3f,%.3f,%.3f\n", scene_path, shadow.size(),
                         ns / ours_s / 1e6, ns / raw_s / 1e6, raw_s / ours_s);
  std::printf("%s primary: treeray %.2f Mrays/s, raw %.2f Mrays/s, ratio %.3f\n",
              scene_path.c_str(), np / ours_p / 1e6, np / raw_p / 1e6, raw_p / ours_p);
  std::printf("%s shadow:  treeray %.2f Mrays/s, raw %.2f Mrays/s, ratio %.3f (checksum %llu)\n",
              scene_path.c_str(), ns / ours_s / 1e6, ns / raw_s / 1e6, raw_s / ours_s,
              static_cast<unsigned long long>(sink % 1000));
  return 0;
}

// A POV-Ray 3.7 scene with the same geometry (every element exported from
// our loader, so meshes are identical), camera, lights and materials as
// close as POV-Ray's model allows.
int ExportPov(const std::string& scene_path, const std::string& pov) {
  auto s = LoadSceneFile(scene_path);
  if (!s.ok()) return Die(s.status());
  std::ofstream o(pov);
  auto vec = [](const Vec3& v) { return absl::StrFormat("<%.9g, %.9g, %.9g>", v.x, v.y, v.z); };
  const CameraSpec& c = s->camera;
  const double aspect = static_cast<double>(s->image.width) / s->image.height;
  // Explicit camera vectors: POV-Ray then needs no handedness change.
  auto p = [&](const Vec3& v) { return vec(v); };
  o << "#version 3.7;\nglobal_settings { assumed_gamma 1.0 max_trace_level "
    << s->render.max_depth + 1 << " ambient_light rgb " << vec(Vec3(1)) << " }\n";
  o << "background { color rgb " << vec(s->render.background) << " }\n";
  const Vec3 f = glm::normalize(c.look_at - c.position);
  const Vec3 r = glm::normalize(glm::cross(f, c.up));
  const Vec3 u = glm::cross(r, f);
  const double h = std::tan(glm::radians(c.vfov_deg) / 2);
  o << "camera { perspective location " << p(c.position) << " direction " << p(f) << " right "
    << p(r * (2 * h * aspect)) << " up " << p(u * (2 * h)) << " }\n";
  for (const Light& l : s->lights) {
    const std::string fade =
        l.falloff == Falloff::kInverseSquare ? " fade_distance 1e-9 fade_power 2" : "";
    if (l.type == Light::Type::kPoint) {
      // POV-Ray's fade is 2/(1+(d/fd)^2); scaled to 1/d^2 with fd -> 0.
      if (l.falloff == Falloff::kInverseSquare)
        o << "light_source { " << p(l.position) << " color rgb " << vec(l.color * 0.5e18)
          << " fade_distance 1e-9 fade_power 2 }\n";
      else
        o << "light_source { " << p(l.position) << " color rgb " << vec(l.color) << " }\n";
    } else if (l.type == Light::Type::kDirectional) {
      o << "light_source { " << p(-l.direction * 1e6) << " color rgb " << vec(l.color)
        << " parallel point_at " << p(Vec3(0)) << " }\n";
    } else {
      const int k = std::max(2, static_cast<int>(std::lround(std::sqrt(l.samples))));
      const Vec3 centre = l.corner + 0.5 * (l.edge1 + l.edge2);
      o << "light_source { " << p(centre) << " color rgb "
        << vec(l.falloff == Falloff::kInverseSquare ? l.color * 0.5e18 : l.color) << " area_light "
        << p(l.edge1) << ", " << p(l.edge2) << ", " << k << ", " << k << " jitter" << fade
        << " }\n";
    }
  }
  auto finish = [&](const Material& m) {
    // POV-Ray's emission scales the pigment, so an emitter without diffuse
    // colour carries its emission as pigment.
    const bool emitter = m.emission != Vec3(0) && m.diffuse == Vec3(0);
    std::string fin = absl::StrFormat(
        "texture { pigment { color rgb %s %s } finish { ambient %s diffuse %d emission %s",
        vec(emitter ? m.emission : m.diffuse),
        m.transmit != Vec3(0)
            ? absl::StrFormat("transmit %.6g", (m.transmit.x + m.transmit.y + m.transmit.z) / 3)
            : "",
        vec(s->render.ambient), emitter ? 0 : 1, emitter ? vec(Vec3(1)) : vec(m.emission));
    if (m.specular != Vec3(0))
      fin +=
          absl::StrFormat(" phong %.6g phong_size %.6g", m.specular.x, std::max(1.0, m.shininess));
    if (m.reflect != Vec3(0) || m.fresnel)
      fin += m.fresnel ? absl::StrFormat(" reflection { %s, 1 fresnel on } conserve_energy",
                                         vec(m.reflect))
                       : absl::StrFormat(" reflection { %s }", vec(m.reflect));
    fin += " }}";
    if (m.transmit != Vec3(0)) fin += absl::StrFormat(" interior { ior %.6g }", m.ior);
    return fin;
  };
  // Triangles of one material go into one mesh2 (POV-Ray's fast mesh).
  for (MaterialId mid = 0; mid < s->materials.size(); ++mid) {
    // By value: the store makes each element on demand (no references
    // into it outlive the loop).
    std::vector<Element> tris;
    for (size_t i = 0; i < s->elements.size(); ++i)
      if (s->elements.material(i) == mid && s->elements.kind(i) == ElementKind::kTriangle)
        tris.push_back(s->elements.Get(i));
    if (!tris.empty()) {
      // Bit-equal points written once, as the mesh file shares them (POV-Ray
      // parses text: a mesh of unshared corners would time its parser).
      struct Shared {
        std::vector<Vec3> points;
        absl::flat_hash_map<std::array<uint64_t, 3>, size_t> index;
        size_t Of(const Vec3& q) {
          std::array<uint64_t, 3> key;
          std::memcpy(key.data(), &q[0], sizeof key);
          auto [it, fresh] = index.try_emplace(key, points.size());
          if (fresh) points.push_back(q);
          return it->second;
        }
      } verts, normals;
      const bool smooth =
          std::any_of(tris.begin(), tris.end(), [](const Element& e) { return e.smooth; });
      std::vector<std::array<size_t, 3>> vi(tris.size()), ni(smooth ? tris.size() : 0);
      for (size_t t = 0; t < tris.size(); ++t) {
        const Element& e = tris[t];
        const Vec3 ng = glm::normalize(glm::cross(e.v[1] - e.v[0], e.v[2] - e.v[0]));
        for (int k = 0; k < 3; ++k) {
          vi[t][k] = verts.Of(e.v[k]);
          // flat triangles among smooth ones get their face normal thrice
          if (smooth) ni[t][k] = normals.Of(e.smooth && e.n[k] != Vec3(0) ? e.n[k] : ng);
        }
      }
      auto indices = [&o](const std::vector<std::array<size_t, 3>>& ix) {
        o << ix.size();
        for (const auto& f : ix) o << ", <" << f[0] << "," << f[1] << "," << f[2] << ">";
      };
      o << "mesh2 { vertex_vectors { " << verts.points.size();
      for (const Vec3& v : verts.points) o << ", " << p(v);
      if (smooth) {
        o << " }\n normal_vectors { " << normals.points.size();
        for (const Vec3& n : normals.points) o << ", " << p(n);
      }
      o << " }\n face_indices { ";
      indices(vi);
      if (smooth) {
        o << " }\n normal_indices { ";
        indices(ni);
      }
      o << " }\n " << finish(s->materials[mid]) << " }\n";
    }
    for (const Element& e : s->elements) {
      if (e.material != mid) continue;
      if (e.kind == ElementKind::kSphere)
        o << "sphere { " << p(e.v[0]) << ", " << e.radius << " " << finish(s->materials[mid])
          << " }\n";
      if (e.kind == ElementKind::kBox)
        o << "box { " << p(e.v[0]) << ", " << p(e.v[1]) << " " << finish(s->materials[mid])
          << " }\n";
    }
  }
  return o ? 0 : Die(absl::InternalError(absl::StrCat(pov, ": cannot write")));
}

// Image difference of two image files (linear, clamped to [0,1]).
int CompareFiles(const std::string& a, const std::string& b) {
  auto x = ReadImage(a);
  if (!x.ok()) return Die(x.status());
  auto y = ReadImage(b);
  if (!y.ok()) return Die(y.status());
  auto d = CompareImagesClamped(*x, *y, 2.0 / 255);
  if (!d.ok()) return Die(d.status());
  std::printf("rmse=%.6f psnr_db=%.3f differing_fraction=%.4f\n", d->rmse, d->psnr,
              d->differing_fraction);
  return 0;
}

// Generated elements as gen_spheres.py makes them: spheres of radius
// 0.3 L / n^(1/3) (+-30%) in an L = 10 cube, uniform or in 8 tight clusters.
std::vector<TreeElement> GeneratedElements(size_t n, bool clustered, uint32_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 0.3);
  std::vector<TreeElement> out;
  out.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    Vec3 c;
    if (clustered) {
      const int k = static_cast<int>(i % 8);
      c = Vec3(k & 1 ? 8 : 2, k & 2 ? 8 : 2, k & 4 ? 8 : 2) + Vec3(g(rng), g(rng), g(rng));
    } else {
      c = Vec3(u(rng), u(rng), u(rng)) * 10.0;
    }
    const double r = 0.3 * 10.0 / std::cbrt(static_cast<double>(n)) * (0.7 + 0.6 * u(rng));
    out.push_back({static_cast<ElementId>(i), PaddedBox(Box{c - Vec3(r), c + Vec3(r)})});
  }
  return out;
}

// A median-split k-d partition of the same elements into n parts (by box
// centre, axes cycling, parts split in proportion): its balance, and how
// many elements straddle a splitting plane (to be split or duplicated).
struct KdResult {
  double max_over_mean = 0;
  uint64_t straddling = 0;
};
KdResult MedianSplit(std::vector<TreeElement> els, uint64_t parts) {
  KdResult r;
  std::vector<uint64_t> sizes;
  std::function<void(std::vector<TreeElement>::iterator, std::vector<TreeElement>::iterator,
                     uint64_t, int)>
      split = [&](auto b, auto e, uint64_t p, int axis) {
        const size_t n = e - b;
        if (p <= 1 || n == 0) {
          sizes.push_back(n);
          for (uint64_t i = 1; i < p; ++i) sizes.push_back(0);
          return;
        }
        const uint64_t pl = p / 2;
        auto mid = b + static_cast<ptrdiff_t>(n * pl / p);
        std::nth_element(b, mid, e, [axis](const TreeElement& x, const TreeElement& y) {
          return x.box.Center()[axis] < y.box.Center()[axis];
        });
        const double plane = mid == e ? 0 : mid->box.Center()[axis];
        for (auto it = b; it != e; ++it)
          r.straddling += it->box.lo[axis] < plane && it->box.hi[axis] > plane;
        split(b, mid, pl, (axis + 1) % 3);
        split(mid, e, p - pl, (axis + 1) % 3);
      };
  split(els.begin(), els.end(), parts, 0);
  const double mean = static_cast<double>(els.size()) / parts;
  r.max_over_mean = *std::max_element(sizes.begin(), sizes.end()) / mean;
  return r;
}

int TreeBench(const std::string& csv_prefix, const std::vector<std::string>& scenes, size_t big) {
  // 1. Build time: `big` generated elements into 63 and 1023 slots, one core.
  {
    std::ofstream out(csv_prefix + "_build.csv");
    out << "elements,distribution,slots,seconds,transfers,max_over_mean,invariants_ok\n";
    for (bool clustered : {false, true})
      for (Slot n : {63u, 1023u}) {
        auto els = GeneratedElements(big, clustered, 7);
        const auto t = Clock::now();
        IntervalTree tree(n, IntervalTree::DefaultCapacity(els.size(), n));
        tree.InsertAll(els);
        const double s = Since(t);
        const bool ok = tree.CheckInvariants().ok();
        out << absl::StrFormat("%d,%s,%d,%.3f,%d,%.4f,%d\n", big,
                               clustered ? "clustered" : "uniform", n, s, tree.transfers(),
                               tree.Balance().max_over_mean, ok);
        std::printf(
            "build %zu %s into %u slots: %.3f s, %llu transfers, max/mean %.3f, invariants %s\n",
            big, clustered ? "clustered" : "uniform", n, s,
            static_cast<unsigned long long>(tree.transfers()), tree.Balance().max_over_mean,
            ok ? "ok" : "VIOLATED");
      }
  }
  // 2. Balance against a median-split k-d partition of the same elements.
  {
    std::ofstream out(csv_prefix + "_balance.csv");
    // root_share: the root's elements over the mean; elements crossing the
    // root's cut can go to neither child, so no valid tree beats it.
    out << "input,elements,slots,tree_max_over_mean,root_over_mean,tree_empty_slots,tree_over_"
           "capacity,"
           "kd_max_over_mean,kd_split_or_duplicated,tree_split_or_duplicated\n";
    auto row = [&](const std::string& name, const std::vector<TreeElement>& els) {
      for (Slot n : {7u, 63u, 255u}) {
        IntervalTree tree(n, IntervalTree::DefaultCapacity(els.size(), n));
        tree.InsertAll(els);
        const TreeBalance b = tree.Balance();
        const KdResult kd = MedianSplit(els, n);
        const double root = b.per_slot[0] / b.mean_per_slot;
        out << absl::StrFormat("%s,%d,%d,%.4f,%.4f,%d,%d,%.4f,%d,0\n", name, els.size(), n,
                               b.max_over_mean, root, b.empty_slots, b.over_capacity,
                               kd.max_over_mean, kd.straddling);
        std::printf(
            "balance %-24s N=%3u: tree max/mean %.3f (root %.3f, empty %llu), k-d %.3f with %llu "
            "split/duplicated\n",
            name.c_str(), n, b.max_over_mean, root, static_cast<unsigned long long>(b.empty_slots),
            kd.max_over_mean, static_cast<unsigned long long>(kd.straddling));
      }
    };
    row("generated-uniform-1M", GeneratedElements(1000000, false, 3));
    row("generated-clustered-1M", GeneratedElements(1000000, true, 3));
    for (const std::string& path : scenes) {
      auto s = LoadSceneFile(path);
      if (!s.ok()) return Die(s.status());
      std::vector<TreeElement> els;
      for (ElementId i = 0; i < s->elements.size(); ++i)
        els.push_back({i, PaddedBox(s->elements[i].Bounds())});
      const std::string name = path.substr(path.find_last_of('/') + 1);
      row(name, els);
    }
  }
  // 3. Edit throughput: random moves on a `big`-element tree of 1023 slots.
  {
    std::ofstream out(csv_prefix + "_edits.csv");
    out << "elements,slots,moves,seconds,moves_per_second,transfers_per_move,invariants_ok\n";
    auto els = GeneratedElements(big, false, 11);
    IntervalTree tree(1023, IntervalTree::DefaultCapacity(els.size(), 1023));
    tree.InsertAll(els);
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-0.25, 0.25);
    const int moves = 20000;
    const uint64_t before = tree.transfers();
    const auto t = Clock::now();
    for (int i = 0; i < moves; ++i) {
      TreeElement& e = els[std::uniform_int_distribution<size_t>(0, els.size() - 1)(rng)];
      const Vec3 d(u(rng), u(rng), u(rng));
      const Box nb{e.box.lo + d, e.box.hi + d};
      if (auto st = tree.Move(e.id, e.box, nb); !st.ok()) return Die(st);
      e.box = nb;
    }
    const double s = Since(t);
    const double per = static_cast<double>(tree.transfers() - before) / moves;
    const bool ok = tree.CheckInvariants().ok();
    out << absl::StrFormat("%d,1023,%d,%.3f,%.0f,%.3f,%d\n", big, moves, s, moves / s, per, ok);
    std::printf(
        "edits: %d random moves on %zu elements / 1023 slots: %.0f moves/s, %.3f transfers per "
        "move, "
        "invariants %s\n",
        moves, big, moves / s, per, ok ? "ok" : "VIOLATED");
  }
  return 0;
}

}  // namespace
}  // namespace treeray

namespace treeray {
// Routing cost per stop: every route of the camera's primary rays and of
// rays from element centres in random directions, walked to its end (no
// hit shortens it), four ways, alternating: planned once where the ray
// starts and walked (what the nodes do, node/ray_protocol.cc), planned by
// the tree descent alone (which Plan leaves for one pass over every box at
// up to 64 slots), by the tree search from the root at every stop, and by
// the scan of every slot at every stop; on the scene placed over N slots by
// the tree's rules.
int RoutingBench(const std::string& scene_path, const std::string& csv,
                 const std::vector<int>& slot_counts) {
  auto loaded = LoadSceneFile(scene_path);
  if (!loaded.ok()) return Die(loaded.status());
  Scene scene = *loaded;
  Recenter(scene, scene.camera.position);
  std::vector<std::pair<Vec3, Vec3>> rays;
  const Camera cam(scene.camera, {160, 120});
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) rays.push_back({cam.position(), cam.Direction(x + 0.5, y + 0.5)});
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 19200 && !scene.elements.empty(); ++i)
    rays.push_back({scene.elements[rng() % scene.elements.size()].Bounds().Center(),
                    glm::normalize(Vec3(u(rng), u(rng), u(rng)))});
  std::ofstream out(csv);
  out << "scene,slots,rays,stops,plan_ns_per_stop,tree_ns_per_stop,scan_ns_per_stop,plan_boxes_per_"
         "stop,"
         "tree_boxes_per_stop,short_rays,short_private_share,short_plan_ns_private,short_plan_ns_"
         "root,descent_ns_per_stop,descent_boxes_per_stop\n";
  // Short segments from element centres (2 % of the scene's size, as a
  // shadow ray to a near light), planned from the element's slot with its
  // private areas and from the root without.
  Box bounds;
  for (const Element& e : scene.elements) bounds.Extend(e.Bounds());
  const double short_len = 0.02 * glm::length(bounds.hi - bounds.lo);
  std::vector<std::pair<Vec3, Vec3>> shorts;
  std::vector<uint32_t> short_ids;
  for (int i = 0; i < 19200 && !scene.elements.empty(); ++i) {
    const uint32_t id = static_cast<uint32_t>(rng() % scene.elements.size());
    shorts.push_back(
        {scene.elements[id].Bounds().Center(), glm::normalize(Vec3(u(rng), u(rng), u(rng)))});
    short_ids.push_back(id);
  }
  for (int n : slot_counts) {
    SceneTree st(scene, static_cast<Slot>(n), 0);
    std::vector<Box> boxes(n + 1);
    for (Slot k = 1; k <= static_cast<Slot>(n); ++k)
      if (st.tree().slot(k).size() > 0) boxes[k] = st.tree().slot(k).CBox();
    const RoutingTable table(boxes);
    uint64_t stops = 0, tests = 0, plan_tests = 0, descent_tests = 0, check = 0, by_descent = 0;
    double plan_s = 0, descent_s = 0, tree_s = 0, scan_s = 0;
    Route route;
    for (int rep = 0; rep < 3; ++rep) {
      auto t = Clock::now();
      for (const auto& [o, d] : rays) {
        table.Plan(o, d, 0, kInfinity, route, kRootSlot, &plan_tests);
        while (!route.empty()) check += route.back(), by_descent += route.back(), route.pop_back();
      }
      plan_s += Since(t);
      t = Clock::now();
      for (const auto& [o, d] : rays) {
        table.PlanByDescent(o, d, 0, kInfinity, route, kRootSlot, &descent_tests);
        while (!route.empty()) by_descent -= route.back(), route.pop_back();
      }
      descent_s += Since(t);
      t = Clock::now();
      for (const auto& [o, d] : rays) {
        double at = -kInfinity;
        Slot after = 0;
        while (auto s = table.Next(o, d, 0, kInfinity, at, after, &tests))
          at = s->t_entry, after = s->slot, ++stops;
        ++stops;  // the last call, which finds the route done
      }
      tree_s += Since(t);
      t = Clock::now();
      for (const auto& [o, d] : rays) {
        double at = -kInfinity;
        Slot after = 0;
        while (auto s = table.NextByScan(o, d, 0, kInfinity, at, after))
          at = s->t_entry, after = s->slot, check -= after;
      }
      scan_s += Since(t);
    }
    std::vector<Slot> slot_of(scene.elements.size(), kRootSlot);
    for (Slot k = 1; k <= static_cast<Slot>(n); ++k)
      for (const auto& [id, box] : st.tree().slot(k).elements()) slot_of[id] = k;
    uint64_t short_private = 0, short_stops = 0;
    double short_private_s = 0, short_root_s = 0;
    for (int rep = 0; rep < 3; ++rep) {
      auto t = Clock::now();
      for (size_t i = 0; i < shorts.size(); ++i) {
        const auto& [o, d] = shorts[i];
        if (table.Plan(o, d, 0, short_len, route, slot_of[short_ids[i]]) != kRootSlot)
          ++short_private;
        short_stops += route.size();
        while (!route.empty()) check += route.back(), route.pop_back();
      }
      short_private_s += Since(t);
      t = Clock::now();
      for (const auto& [o, d] : shorts) {
        table.Plan(o, d, 0, short_len, route);
        while (!route.empty()) check -= route.back(), route.pop_back();
      }
      short_root_s += Since(t);
    }
    if (check != 0 || by_descent != 0)
      return Die(
          absl::InternalError("routing: the planned routes and the scan gave different slots"));
    const double short_per = static_cast<double>(std::max<uint64_t>(short_stops, 1));
    const double per = static_cast<double>(stops);
    out << absl::StrFormat("%s,%d,%d,%llu,%.1f,%.1f,%.1f,%.1f,%.1f,%d,%.3f,%.1f,%.1f,%.1f,%.1f\n",
                           scene_path, n, rays.size(), static_cast<unsigned long long>(stops / 3),
                           1e9 * plan_s / per, 1e9 * tree_s / per, 1e9 * scan_s / per,
                           static_cast<double>(plan_tests) / per, static_cast<double>(tests) / per,
                           shorts.size(),
                           static_cast<double>(short_private) / (3.0 * shorts.size()),
                           1e9 * short_private_s / short_per, 1e9 * short_root_s / short_per,
                           1e9 * descent_s / per, static_cast<double>(descent_tests) / per);
    std::printf(
        "%s N=%d short rays: %.1f%% searched from a private area, planned %.1f ns/stop (from the "
        "root %.1f)\n",
        scene_path.c_str(), n, 100.0 * short_private / (3.0 * shorts.size()),
        1e9 * short_private_s / short_per, 1e9 * short_root_s / short_per);
    std::printf(
        "%s N=%d: %.2f stops/ray, planned %.1f ns/stop (%.1f boxes; by the descent alone %.1f, "
        "%.1f "
        "boxes), tree %.1f ns/stop (%.1f boxes), scan %.1f ns/stop\n",
        scene_path.c_str(), n, per / 3 / rays.size(), 1e9 * plan_s / per,
        static_cast<double>(plan_tests) / per, 1e9 * descent_s / per,
        static_cast<double>(descent_tests) / per, 1e9 * tree_s / per,
        static_cast<double>(tests) / per, 1e9 * scan_s / per);
  }
  return 0;
}

// Input speed (issue 9): a binary PLY read by ReadMesh, or a scene JSON
// parsed by StreamScene with its elements counted and dropped (the
// coordinator's validation of an upload), best of `repeat` after one
// warm-up read, in MB/s of the file.
int ReadBench(const std::string& path, int repeat) {
  std::error_code ec;
  const double mb = static_cast<double>(std::filesystem::file_size(path, ec)) / 1e6;
  if (ec) {
    std::fprintf(stderr, "%s: cannot read\n", path.c_str());
    return 1;
  }
  const bool json = absl::EndsWith(path, ".json");
  struct Counter final : ElementSink {
    absl::Status Add(const Element&) override {
      ++n;
      return absl::OkStatus();
    }
    uint64_t n = 0;
  };
  double best = 1e30;
  uint64_t elements = 0;
  for (int r = 0; r <= repeat; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    absl::Status st;
    Counter counter;
    if (json) {
      std::ifstream in(path, std::ios::binary);
      const std::string base = std::filesystem::path(path).parent_path().string();
      auto parsed = StreamScene(
          in, [&base](const std::string& f) { return base + "/" + f; }, counter);
      st = parsed.status();
    } else {
      st = ReadMesh(path, [&counter](const MeshVertices&, absl::Span<const MeshTriangle> tris) {
        counter.n += tris.size();
        return absl::OkStatus();
      });
    }
    if (!st.ok()) {
      std::fprintf(stderr, "%s\n", std::string(st.message()).c_str());
      return 1;
    }
    elements = counter.n;
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (r > 0) best = std::min(best, s);
  }
  std::printf("file,megabytes,elements,best_s,megabytes_per_s\n%s,%.1f,%llu,%.3f,%.0f\n",
              path.c_str(), mb, static_cast<unsigned long long>(elements), best, mb / best);
  return 0;
}

// Whole frames: treeray's embedded N = 1 (the CLI's code) against the raw
// Embree tracer of raw_frame.h, same scene, size and threads, alternating
// `repeat` times in this process; the medians of each one's trace phase.
int FrameRaw(const std::string& scene_path, const std::string& csv, int threads, int repeat,
             const std::string& raw_image, int width, int height, RawEmbreeSettings raw_settings) {
  auto scene = LoadSceneFile(scene_path);
  if (!scene.ok()) return Die(scene.status());
  if (width > 0) scene->image.width = width;
  if (height > 0) scene->image.height = height;
  std::vector<double> ours_s, raw_s;
  FrameResult ours;
  RawFrame raw;
  for (int rep = 0; rep < repeat; ++rep) {
    RenderOptions o;
    o.threads = threads;
    auto r = RenderFrame(*scene, o);
    if (!r.ok()) return Die(r.status());
    ours_s.push_back(r->stats.trace_seconds);
    ours = std::move(*r);
    auto x = RenderRawFrame(*scene, threads, raw_settings);
    if (!x.ok()) return Die(x.status());
    raw_s.push_back(x->trace_seconds);
    raw = std::move(*x);
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const double ot = median(ours_s), rt = median(raw_s);
  const TraceCounters& c = ours.stats.counters;
  const double ours_rays = static_cast<double>(c.TotalRays()),
               raw_rays = static_cast<double>(raw.total_rays());
  auto diff = CompareImagesClamped(ours.image, raw.image);
  if (!diff.ok()) return Die(diff.status());
  if (!raw_image.empty())
    if (absl::Status st = WriteImage(raw.image, raw_image); !st.ok()) return Die(st);
  std::ofstream out(csv, std::ios::app);
  if (out.tellp() == 0)
    out << "scene,width,height,spp,threads,treeray_rays,raw_rays,treeray_primary,treeray_shadow,"
           "treeray_reflected,treeray_refracted,raw_primary,raw_shadow,raw_reflected,raw_refracted,"
           "treeray_trace_s,raw_trace_s,treeray_mrays_s,raw_mrays_s,ratio,rmse_vs_raw,raw_compact,"
           "raw_filter\n";
  const double om = ours_rays / ot / 1e6, rm = raw_rays / rt / 1e6;
  out << absl::StrFormat(
      "%s,%d,%d,%d,%d,%.0f,%.0f,%d,%d,%d,%d,%d,%d,%d,%d,%.4f,%.4f,%.3f,%.3f,%.3f,%.5f,%d,%d\n",
      std::filesystem::path(scene_path).stem().string(), scene->image.width, scene->image.height,
      scene->render.spp, threads, ours_rays, raw_rays, c.rays[0], c.rays[1], c.rays[2], c.rays[3],
      raw.rays[0], raw.rays[1], raw.rays[2], raw.rays[3], ot, rt, om, rm, om / rm, diff->rmse,
      raw_settings.compact ? 1 : 0, raw_settings.filter ? 1 : 0);
  std::printf(
      "%s: treeray %.2f Mrays/s (%.0f rays, %.3f s), raw Embree %.2f Mrays/s (%.0f rays, %.3f s): "
      "%.3fx; RMSE between the images %.5f\n",
      scene_path.c_str(), om, ours_rays, ot, rm, raw_rays, rt, om / rm, diff->rmse);
  return 0;
}

}  // namespace treeray

int main(int argc, char** argv) {
  std::vector<std::string> a(argv + 1, argv + argc);
  if (a.size() >= 3 && a[0] == "error-time") {
    std::vector<int> spps = {1, 2, 4, 8, 16, 32, 64};
    int ref = 256;
    for (size_t i = 3; i + 1 < a.size(); i += 2) {
      if (a[i] == "--ref") (void)absl::SimpleAtoi(a[i + 1], &ref);
      if (a[i] == "--spps") {
        spps.clear();
        for (absl::string_view t : absl::StrSplit(a[i + 1], ',')) {
          int v = 0;
          if (absl::SimpleAtoi(t, &v)) spps.push_back(v);
        }
      }
    }
    return treeray::ErrorTime(a[1], a[2], spps, ref);
  }
  if (a.size() >= 3 && a[0] == "embree-raw") {
    int repeat = 5;
    if (a.size() >= 5 && a[3] == "--repeat") (void)absl::SimpleAtoi(a[4], &repeat);
    return treeray::EmbreeRaw(a[1], a[2], repeat);
  }
  if (a.size() >= 3 && a[0] == "frame-raw") {
    int threads = 2, repeat = 3, width = 0, height = 0, compact = 0, filter = 0;
    std::string image;
    for (size_t i = 3; i + 1 < a.size(); i += 2) {
      if (a[i] == "--threads") (void)absl::SimpleAtoi(a[i + 1], &threads);
      if (a[i] == "--repeat") (void)absl::SimpleAtoi(a[i + 1], &repeat);
      if (a[i] == "--image") image = a[i + 1];
      if (a[i] == "--width") (void)absl::SimpleAtoi(a[i + 1], &width);
      if (a[i] == "--height") (void)absl::SimpleAtoi(a[i + 1], &height);
      if (a[i] == "--raw_compact") (void)absl::SimpleAtoi(a[i + 1], &compact);
      if (a[i] == "--raw_filter") (void)absl::SimpleAtoi(a[i + 1], &filter);
    }
    return treeray::FrameRaw(a[1], a[2], threads, std::max(1, repeat), image, width, height,
                             {.compact = compact != 0, .filter = filter != 0});
  }
  if (a.size() >= 2 && a[0] == "tree") {
    size_t big = 1000000;
    std::vector<std::string> scenes;
    for (size_t i = 2; i < a.size(); ++i) {
      if (a[i] == "--elements" && i + 1 < a.size()) {
        (void)absl::SimpleAtoi(a[++i], &big);
      } else {
        scenes.push_back(a[i]);
      }
    }
    return treeray::TreeBench(a[1], scenes, big);
  }
  if (a.size() >= 3 && a[0] == "routing") {
    std::vector<int> counts = {7, 63, 255, 1023};
    if (a.size() >= 5 && a[3] == "--nodes") {
      counts.clear();
      for (absl::string_view t : absl::StrSplit(a[4], ',')) {
        int v = 0;
        if (absl::SimpleAtoi(t, &v) && v > 0) counts.push_back(v);
      }
    }
    return treeray::RoutingBench(a[1], a[2], counts);
  }
  if (a.size() == 3 && a[0] == "compare") return treeray::CompareFiles(a[1], a[2]);
  if (a.size() >= 2 && a[0] == "read") {
    int repeat = 3;
    if (a.size() >= 4 && a[2] == "--repeat") (void)absl::SimpleAtoi(a[3], &repeat);
    return treeray::ReadBench(a[1], repeat);
  }
  if (a.size() == 3 && a[0] == "export-pov") return treeray::ExportPov(a[1], a[2]);
  if (a.size() >= 4 && a[0] == "model-load") {
    int repeat = 5;
    if (a.size() >= 6 && a[4] == "--repeat") (void)absl::SimpleAtoi(a[5], &repeat);
    return treeray::ModelLoadBench(a[1], a[2], a[3], repeat);
  }
  std::fprintf(stderr,
               "usage: treeray_bench error-time|embree-raw|frame-raw|export-pov SCENE OUT [...] | "
               "read FILE | model-load MODEL PLY_OUT CSV [--repeat N]\n");
  return 2;
}
