// The scene's wire on arbitrary bytes, as a node receives it: element
// batches (DecodeElements, what placement runs on every batch), a node's
// configuration (NodeServiceImpl::ConfigureSlot: slots, peers, materials, lights) and
// a frame's render settings. The first byte picks the message.
// TREERAY_FUZZ_SEEDS=DIR writes a seed corpus and exits.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "cluster/scene_wire.h"
#include "node/node_service.h"
#include "proto/cluster.pb.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

using namespace treeray;

constexpr uint32_t kElements = 1000;
constexpr size_t kMaterials = 4;

void Write(const char* dir, int n, char kind, const google::protobuf::Message& m) {
  fuzz::WriteSeed(dir, n, kind, m.SerializeAsString());
}

void WriteSeeds(const char* dir) {
  ElementBatchWriter w;
  Element tri;
  tri.v = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  tri.material = 1;
  w.Add(3, tri);
  Element smooth = tri;
  smooth.n = {Vec3(0, 0, 1), Vec3(0, 0, 1), Vec3(0, 0, 1)};
  w.Add(4, smooth);
  Element sphere;
  sphere.kind = ElementKind::kSphere;
  sphere.v[0] = Vec3(1, 2, 3);
  sphere.radius = 0.5;
  w.Add(5, sphere);
  Element box;
  box.kind = ElementKind::kBox;
  box.v[0] = Vec3(-1);
  box.v[1] = Vec3(1);
  w.Add(6, box);
  Write(dir, 0, 0, w.Take());
  wire::NodeConfig config;
  config.set_slot(2);
  config.set_slot_count(3);
  for (int i = 0; i < 3; ++i) config.add_peers("127.0.0.1:" + std::to_string(7000 + i));
  Material m;
  m.reflect = Vec3(0.2);
  ToWire(m, *config.add_materials());
  Light l;
  l.type = Light::Type::kQuad;
  l.edge1 = Vec3(1, 0, 0);
  l.edge2 = Vec3(0, 1, 0);
  ToWire(l, *config.add_lights());
  config.set_element_count(kElements);
  config.set_ray_reach(10);
  Write(dir, 1, 1, config);
  wire::RenderSettings rs;
  rs.set_width(16);
  rs.set_height(8);
  rs.set_max_depth(3);
  rs.set_spp(2);
  rs.set_camera_vfov_deg(40);
  rs.mutable_camera_look_at()->set_z(-1);
  rs.mutable_camera_up()->set_y(1);
  Write(dir, 2, 2, rs);
}

NodeServiceImpl& Host() {
  static NodeServiceImpl* host = [] {
    NodeOptions o;
    o.threads = 1;
    return new NodeServiceImpl(o);
  }();
  return *host;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) { return fuzz::SeedsOnRequest(WriteSeeds); }

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const void* body = data + 1;
  const int n = static_cast<int>(size - 1);
  switch (data[0] % 3) {
    case 0: {
      wire::ElementBatch batch;
      if (!batch.ParseFromArray(body, n)) return 0;
      (void)DecodeElements(batch, kElements, kMaterials,
                           [](ElementId id, const Element& e, absl::string_view) {
                             // What a batch gives must keep the limits it was checked against.
                             if (id >= kElements || e.material >= kMaterials) __builtin_trap();
                             return absl::OkStatus();
                           });
      break;
    }
    case 1: {
      wire::NodeConfig config;
      if (!config.ParseFromArray(body, n)) return 0;
      if (config.slot_count() > 4096 || config.peers_size() > 4096) return 0;  // memory, not logic
      (void)Host().ConfigureSlot(config);
      break;
    }
    case 2: {
      wire::RenderSettings rs;
      if (!rs.ParseFromArray(body, n)) return 0;
      (void)FromWire(rs);
      break;
    }
  }
  return 0;
}
