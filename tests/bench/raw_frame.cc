#include "tests/bench/raw_frame.h"

#include <embree3/rtcore.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/camera.h"
#include "common/embree_device.h"
#include "common/optics.h"
#include "common/ray.h"
#include "common/shading.h"

namespace treeray {
namespace {

using Clock = std::chrono::steady_clock;
using F3 = glm::vec3;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

constexpr int kTile = 8;  // pixels on a side: 64 pixels, 64·spp primaries per task

// Wächter and Binder's offset ("A Fast and Robust Method for Avoiding
// Self-Intersection", Ray Tracing Gems 6): a few float ulps along n.
F3 OffsetRay(const F3& p, const F3& n) {
  constexpr float kOrigin = 1.0f / 32.0f, kFloatScale = 1.0f / 65536.0f, kIntScale = 256.0f;
  F3 out;
  for (int a = 0; a < 3; ++a) {
    const int of = static_cast<int>(kIntScale * n[a]);
    int bits;
    std::memcpy(&bits, &p[a], 4);
    bits += p[a] < 0 ? -of : of;
    float moved;
    std::memcpy(&moved, &bits, 4);
    out[a] = std::fabs(p[a]) < kOrigin ? p[a] + kFloatScale * n[a] : moved;
  }
  return out;
}

// A radiance ray waiting for its packet.
struct Pending {
  F3 o, d;
  F3 weight;
  uint32_t pixel;
  uint32_t sample;
  uint64_t path;
  uint8_t depth;
  uint8_t type;
};

// A shadow ray: what it adds to its pixel when nothing blocks it.
struct Shadow {
  F3 o, d;
  float tfar;
  F3 add;
  uint32_t pixel;
};

struct Geometry {
  RTCScene scene = nullptr;
  std::vector<MaterialId> tri_material, sphere_material;
  std::vector<float> tri_normals;  // 9 per triangle when the scene has smooth triangles
  bool smooth = false;
};

class Tracer {
 public:
  Tracer(const Scene& s, const Geometry& g, std::vector<Vec3>& film)
      : s_(s), g_(g), film_(film), cam_(s.camera, s.image) {
    rtcInitIntersectContext(&coherent_);
    coherent_.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    rtcInitIntersectContext(&incoherent_);
    cur_.reserve(4096);
    next_.reserve(4096);
    shadows_.reserve(4 * kRawPacket);
  }

  void Tile(int tx, int ty) {
    const int w = s_.image.width, h = s_.image.height, spp = s_.render.spp;
    cur_.clear();
    // 2x4 pixel blocks per packet of 8: neighbours share traversal.
    for (int by = ty; by < std::min(h, ty + kTile); by += 2)
      for (int bx = tx; bx < std::min(w, tx + kTile); bx += 4)
        for (int sample = 0; sample < spp; ++sample)
          for (int y = by; y < std::min(h, by + 2); ++y)
            for (int x = bx; x < std::min(w, bx + 4); ++x) {
              const uint32_t pixel = static_cast<uint32_t>(y * w + x);
              const RayWork r = MakePrimaryRay(cam_, w, s_.render.seed, spp, pixel,
                                               static_cast<uint32_t>(sample));
              cur_.push_back(
                  {F3(r.origin), F3(r.dir), F3(1), pixel, static_cast<uint32_t>(sample), 1, 0, 0});
            }
    bool coherent = true;
    while (!cur_.empty()) {
      next_.clear();
      for (size_t i = 0; i < cur_.size(); i += kRawPacket)
        TracePacket(&cur_[i], std::min<size_t>(kRawPacket, cur_.size() - i), coherent);
      FlushShadows();
      cur_.swap(next_);
      coherent = false;
    }
  }

  std::array<uint64_t, 4> rays{};

 private:
  void TracePacket(const Pending* p, size_t n, bool coherent) {
    alignas(64) RTCRayHit8 rh;
    alignas(32) int valid[kRawPacket];
    for (size_t k = 0; k < kRawPacket; ++k) {
      valid[k] = k < n ? -1 : 0;
      if (k >= n) continue;
      rh.ray.org_x[k] = p[k].o.x;
      rh.ray.org_y[k] = p[k].o.y;
      rh.ray.org_z[k] = p[k].o.z;
      rh.ray.dir_x[k] = p[k].d.x;
      rh.ray.dir_y[k] = p[k].d.y;
      rh.ray.dir_z[k] = p[k].d.z;
      rh.ray.tnear[k] = 0;
      rh.ray.tfar[k] = INFINITY;
      rh.ray.time[k] = 0;
      rh.ray.mask[k] = ~0u;
      rh.ray.flags[k] = 0;
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      ++rays[p[k].type];
    }
    rtcIntersect8(valid, g_.scene, coherent ? &coherent_ : &incoherent_, &rh);
    for (size_t k = 0; k < n; ++k) Shade(p[k], rh, k);
  }

  void Shade(const Pending& r, const RTCRayHit8& rh, size_t k) {
    const RenderSettings& rs = s_.render;
    Vec3& px = film_[r.pixel];
    if (rh.hit.geomID[k] == RTC_INVALID_GEOMETRY_ID) {
      px += Vec3(r.weight) * rs.background;
      return;
    }
    const unsigned prim = rh.hit.primID[k];
    const bool tri = rh.hit.geomID[k] == 0;
    const Material& m = s_.materials[tri ? g_.tri_material[prim] : g_.sphere_material[prim]];
    const F3 p = r.o + rh.ray.tfar[k] * r.d;
    F3 ng = glm::normalize(F3(rh.hit.Ng_x[k], rh.hit.Ng_y[k], rh.hit.Ng_z[k]));
    const bool entering = glm::dot(ng, r.d) < 0;
    if (!entering) ng = -ng;  // towards the viewer
    F3 n = ng;
    if (tri && g_.smooth) {
      const float* vn = &g_.tri_normals[9 * static_cast<size_t>(prim)];
      const float u = rh.hit.u[k], v = rh.hit.v[k];
      const F3 sn = (1 - u - v) * F3(vn[0], vn[1], vn[2]) + u * F3(vn[3], vn[4], vn[5]) +
                    v * F3(vn[6], vn[7], vn[8]);
      if (sn != F3(0)) n = glm::normalize(glm::dot(sn, ng) < 0 ? -sn : sn);
    }
    const Vec3 weight(r.weight);
    px += weight * (m.emission + rs.ambient * m.diffuse);
    const F3 above = OffsetRay(p, ng);
    if (m.HasDirectLighting()) {
      for (size_t li = 0; li < s_.lights.size(); ++li) {
        const Light& light = s_.lights[li];
        const int samples = light.type == Light::Type::kQuad ? light.samples : 1;
        const Vec3 color = light.type == Light::Type::kQuad
                               ? light.color / static_cast<double>(samples)
                               : light.color;
        for (int smp = 0; smp < samples; ++smp) {
          F3 l;
          float dist = INFINITY;
          if (light.type == Light::Type::kDirectional) {
            l = F3(-light.direction);
          } else {
            const F3 to =
                F3(*LightSampleTarget(light, li, smp, rs.seed, r.pixel, r.sample, r.path)) - p;
            dist = glm::length(to);
            if (!(dist > 0)) continue;
            l = to / dist;
          }
          const float ndotl = glm::dot(n, l);
          if (ndotl <= 0) continue;
          const double att = light.falloff == Falloff::kInverseSquare && std::isfinite(dist)
                                 ? 1.0 / (dist * dist)
                                 : 1.0;
          Vec3 brdf = m.diffuse * static_cast<double>(ndotl);
          if (m.specular != Vec3(0)) {
            const float rv = glm::dot(2 * ndotl * n - l, -r.d);
            if (rv > 0) brdf += m.specular * std::pow(static_cast<double>(rv), m.shininess);
          }
          const Vec3 add = weight * color * att * brdf;
          if (add == Vec3(0)) continue;
          shadows_.push_back({above, l, dist, F3(add), r.pixel});
          if (shadows_.size() == kRawPacket) FlushShadows();
        }
      }
    }
    if (r.depth >= rs.max_depth || (m.reflect == Vec3(0) && m.transmit == Vec3(0))) return;
    const SplitWeights sw =
        SplitReflectTransmit(m.reflect, m.transmit, m.fresnel, m.ior, entering, Vec3(r.d), Vec3(n));
    auto spawn = [&](RayType type, const F3& o, const F3& d, const Vec3& factor, uint64_t branch) {
      const Vec3 w = weight * factor;
      if (!(w.x > rs.min_weight || w.y > rs.min_weight || w.z > rs.min_weight)) return;
      next_.push_back({o, d, F3(w), r.pixel, r.sample, r.path * 3 + branch,
                       static_cast<uint8_t>(r.depth + 1), static_cast<uint8_t>(type)});
    };
    if (sw.reflect != Vec3(0))
      spawn(RayType::kReflected, above, glm::normalize(glm::reflect(r.d, n)), sw.reflect, 1);
    if (sw.transmit != Vec3(0) && sw.refracted_dir)
      spawn(RayType::kRefracted, OffsetRay(p, -ng), F3(*sw.refracted_dir), sw.transmit, 2);
  }

  void FlushShadows() {
    if (shadows_.empty()) return;
    alignas(64) RTCRay8 ray;
    alignas(32) int valid[kRawPacket];
    const size_t n = shadows_.size();
    for (size_t k = 0; k < kRawPacket; ++k) {
      valid[k] = k < n ? -1 : 0;
      if (k >= n) continue;
      const Shadow& sh = shadows_[k];
      ray.org_x[k] = sh.o.x;
      ray.org_y[k] = sh.o.y;
      ray.org_z[k] = sh.o.z;
      ray.dir_x[k] = sh.d.x;
      ray.dir_y[k] = sh.d.y;
      ray.dir_z[k] = sh.d.z;
      ray.tnear[k] = 0;
      ray.tfar[k] =
          std::isinf(sh.tfar) ? INFINITY : sh.tfar * (1 - 1e-5f);  // stop short of the light
      ray.time[k] = 0;
      ray.mask[k] = ~0u;
      ray.flags[k] = 0;
    }
    rays[static_cast<int>(RayType::kShadow)] += n;
    rtcOccluded8(valid, g_.scene, &incoherent_, &ray);
    for (size_t k = 0; k < n; ++k)
      if (ray.tfar[k] >= 0) film_[shadows_[k].pixel] += Vec3(shadows_[k].add);
    shadows_.clear();
  }

  const Scene& s_;
  const Geometry& g_;
  std::vector<Vec3>& film_;
  const Camera cam_;
  RTCIntersectContext coherent_, incoherent_;
  std::vector<Pending> cur_, next_;
  std::vector<Shadow> shadows_;
};

absl::StatusOr<Geometry> BuildGeometry(RTCDevice device, const Scene& s,
                                       RawEmbreeSettings settings) {
  Geometry g;
  std::vector<std::array<Vec3, 3>> tris;
  std::vector<std::array<Vec3, 3>> normals;
  std::vector<glm::vec4> spheres;
  for (size_t i = 0; i < s.elements.size(); ++i) {
    const Element e = s.elements[i];
    switch (e.kind) {
      case ElementKind::kTriangle:
        tris.push_back(e.v);
        normals.push_back(e.n);
        g.smooth |= e.n[0] != Vec3(0);
        g.tri_material.push_back(e.material);
        break;
      case ElementKind::kSphere:
        spheres.emplace_back(F3(e.v[0]), static_cast<float>(e.radius));
        g.sphere_material.push_back(e.material);
        break;
      case ElementKind::kBox: {
        const Vec3 lo = e.v[0], hi = e.v[1];
        auto corner = [&](int c) {
          return Vec3(c & 1 ? hi.x : lo.x, c & 2 ? hi.y : lo.y, c & 4 ? hi.z : lo.z);
        };
        // Two triangles per face, wound outward.
        static constexpr int kFaces[6][4] = {{0, 2, 6, 4}, {1, 5, 7, 3}, {0, 4, 5, 1},
                                             {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 6, 7, 5}};
        for (const auto& f : kFaces) {
          for (const auto& t :
               {std::array<int, 3>{f[0], f[1], f[2]}, std::array<int, 3>{f[0], f[2], f[3]}}) {
            tris.push_back({corner(t[0]), corner(t[1]), corner(t[2])});
            normals.push_back({});
            g.tri_material.push_back(e.material);
          }
        }
        break;
      }
    }
  }
  g.scene = rtcNewScene(device);
  rtcSetSceneFlags(g.scene, settings.compact ? RTC_SCENE_FLAG_ROBUST | RTC_SCENE_FLAG_COMPACT
                                             : RTC_SCENE_FLAG_ROBUST);
  rtcSetSceneBuildQuality(g.scene, RTC_BUILD_QUALITY_HIGH);
  RTCGeometry tg = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  if (settings.filter) {
    // Accepts every hit: what a callback per candidate costs Embree's
    // traversal, without the node's exact test in it.
    auto accept = [](const RTCFilterFunctionNArguments*) {};
    rtcSetGeometryIntersectFilterFunction(tg, accept);
    rtcSetGeometryOccludedFilterFunction(tg, accept);
  }
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(
      tg, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), 3 * tris.size()));
  auto* ix = static_cast<unsigned*>(rtcSetNewGeometryBuffer(
      tg, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(unsigned), tris.size()));
  if (g.smooth) g.tri_normals.resize(9 * tris.size());
  for (size_t i = 0; i < tris.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      for (int a = 0; a < 3; ++a) {
        v[9 * i + 3 * k + a] = static_cast<float>(tris[i][k][a]);
        if (g.smooth) g.tri_normals[9 * i + 3 * k + a] = static_cast<float>(normals[i][k][a]);
      }
      ix[3 * i + k] = static_cast<unsigned>(3 * i + k);
    }
  rtcCommitGeometry(tg);
  rtcAttachGeometryByID(g.scene, tg, 0);
  rtcReleaseGeometry(tg);
  if (!spheres.empty()) {
    RTCGeometry sg = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_SPHERE_POINT);
    auto* sv = static_cast<glm::vec4*>(rtcSetNewGeometryBuffer(
        sg, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, sizeof(glm::vec4), spheres.size()));
    std::copy(spheres.begin(), spheres.end(), sv);
    rtcCommitGeometry(sg);
    rtcAttachGeometryByID(g.scene, sg, 1);
    rtcReleaseGeometry(sg);
  }
  rtcCommitScene(g.scene);
  if (rtcGetDeviceError(device) != RTC_ERROR_NONE)
    return absl::InternalError("raw frame: Embree build failed");
  return g;
}

}  // namespace

absl::StatusOr<RawFrame> RenderRawFrame(Scene scene, int threads, RawEmbreeSettings settings) {
  Recenter(scene, scene.camera.position);
  auto device = EmbreeDevice::Create(absl::StrCat("threads=", threads));
  if (!device.ok()) return device.status();
  RawFrame out;
  auto t = Clock::now();
  auto geometry = BuildGeometry((*device)->get(), scene, settings);
  if (!geometry.ok()) return geometry.status();
  out.build_seconds = Since(t);

  const int w = scene.image.width, h = scene.image.height;
  std::vector<Vec3> film(static_cast<size_t>(w) * h, Vec3(0));
  const int tiles_x = (w + kTile - 1) / kTile, tiles = tiles_x * ((h + kTile - 1) / kTile);
  std::atomic<int> next{0};
  std::vector<std::array<uint64_t, 4>> rays(threads);
  t = Clock::now();
  std::vector<std::thread> pool;
  for (int i = 0; i < threads; ++i)
    pool.emplace_back([&, i] {
      Tracer tracer(scene, *geometry, film);  // tiles own their pixels: no locks
      for (int tile; (tile = next.fetch_add(1)) < tiles;)
        tracer.Tile(tile % tiles_x * kTile, tile / tiles_x * kTile);
      rays[i] = tracer.rays;
    });
  for (auto& th : pool) th.join();
  out.trace_seconds = Since(t);
  rtcReleaseScene(geometry->scene);
  for (const auto& r : rays)
    for (int k = 0; k < 4; ++k) out.rays[k] += r[k];
  out.image = Image(w, h);
  for (size_t i = 0; i < film.size(); ++i)
    out.image.pixels[i] = film[i] / static_cast<double>(scene.render.spp);
  return out;
}

}  // namespace treeray
