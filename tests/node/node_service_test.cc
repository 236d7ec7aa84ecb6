// A node host behind its gRPC service: placement through the nodes makes
// the in-memory tree's choices, and what a node is sent is validated.
#include "node/node_service.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <optional>
#include <thread>

#include "cluster/frame_settings.h"
#include "cluster/scene_wire.h"
#include "cluster/transport.h"
#include "common/placement_plan.h"
#include "common/scene_loader.h"
#include "common/scene_tree.h"
#include "node/in_process_nodes.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

// The coordinator's key the tests' nodes trust; Configure and Place carry it.
constexpr uint64_t kKey = 0x7ee5a7;

absl::StatusOr<std::unique_ptr<InProcessNodes>> StartNodes(Slot n) {
  auto nodes = InProcessNodes::Start(n, 1);
  if (nodes.ok()) (*nodes)->TrustCoordinator(kKey);
  return nodes;
}

wire::NodeConfig Config(const Scene& scene, Slot slot, Slot n, uint64_t capacity) {
  wire::NodeConfig c;
  c.set_slot(slot);
  c.set_slot_count(n);
  c.set_capacity(capacity);
  for (Slot k = 1; k <= n; ++k) c.add_peers(InProcessNodes::Address(k));
  for (const Material& m : scene.materials) ToWire(m, *c.add_materials());
  for (const Light& l : scene.lights) ToWire(l, *c.add_lights());
  c.set_element_count(static_cast<uint32_t>(scene.elements.size()));
  c.set_scene_version(1);
  c.set_texture_count(static_cast<uint32_t>(scene.textures.size()));
  if (LeftSlot(slot) <= n) {
    // The coordinator's boundaries: from a sample of the padded boxes.
    BoxSample sample;
    for (ElementId id = 0; id < scene.elements.size(); ++id)
      sample.Add(id, PaddedBox(scene.elements[id].Bounds()));
    const SlotSplit split = PlacementPlan::FromSample(sample, n, capacity).split(slot);
    c.mutable_split()->set_left_below(split.left_below);
    c.mutable_split()->set_right_above(split.right_above);
  }
  return c;
}

// A stub for each of the `n` in-process nodes, each configured for its slot.
std::vector<std::unique_ptr<wire::NodeService::Stub>> ConfiguredTree(InProcessNodes& nodes,
                                                                     const Scene& scene, Slot n,
                                                                     uint64_t capacity) {
  std::vector<std::unique_ptr<wire::NodeService::Stub>> stubs;
  for (Slot k = 1; k <= n; ++k) {
    stubs.push_back(wire::NodeService::NewStub(nodes.channels()(InProcessNodes::Address(k))));
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    wire::Empty empty;
    EXPECT_TRUE(stubs.back()->Configure(&ctx, Config(scene, k, n, capacity), &empty).ok())
        << "slot " << k;
  }
  return stubs;
}

grpc::Status Place(wire::NodeService::Stub& root, const wire::ElementBatch& batch,
                   wire::PlaceReply* reply) {
  grpc::ClientContext ctx;
  AddClusterKey(ctx, kKey);
  auto writer = root.Place(&ctx, reply);
  writer->Write(batch);
  writer->WritesDone();
  return writer->Finish();
}

TEST(NodeHost, PlacementThroughTheNodesEqualsTheInMemoryTree) {
  auto loaded = LoadSceneFile(::treeray::testing::ScenePath("bunny.json"));
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Scene scene = *loaded;
  Recenter(scene, scene.camera.position);
  ElementBatchWriter writer;
  for (ElementId id = 0; id < scene.elements.size(); ++id) writer.Add(id, scene.elements[id]);
  const wire::ElementBatch elements = writer.Take();
  for (Slot n : {1u, 3u, 7u, 15u}) {
    SCOPED_TRACE(n);
    const uint64_t capacity = IntervalTree::DefaultCapacity(scene.elements.size(), n);
    auto nodes = StartNodes(n);
    ASSERT_TRUE(nodes.ok()) << nodes.status();
    const auto stubs = ConfiguredTree(**nodes, scene, n, capacity);
    wire::PlaceReply reply;
    const grpc::Status st = Place(*stubs[0], elements, &reply);
    ASSERT_TRUE(st.ok()) << st.error_message();
    ASSERT_EQ(reply.slots_size(), static_cast<int>(n));
    const SceneTree model(scene, n, capacity);
    for (const wire::SlotSummary& s : reply.slots()) {
      const SlotState& m = model.tree().slot(s.slot());
      EXPECT_EQ(s.elements(), m.size()) << "slot " << s.slot();
      auto c = FromWire(s.c_box(), "c_box");
      ASSERT_TRUE(c.ok());
      if (m.size() > 0) {
        EXPECT_EQ(c->lo, m.CBox().lo) << "slot " << s.slot();
        EXPECT_EQ(c->hi, m.CBox().hi) << "slot " << s.slot();
      }
      grpc::ClientContext ctx;
      wire::NodeStatus status;
      ASSERT_TRUE(stubs[s.slot() - 1]->GetStatus(&ctx, wire::Empty(), &status).ok());
      EXPECT_EQ(status.elements(), m.size());
      // The process's memory, as `treeray status` shows it: the heap in
      // use holds at least this slot's elements.
      EXPECT_GT(status.resident_bytes(), status.heap_in_use_bytes() / 2);
#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
      // (A sanitizer's allocator answers mallinfo2 with zeros.)
      EXPECT_GT(status.heap_in_use_bytes(), m.size() * sizeof(double) * 4);
#endif
    }
  }
}

// A node keeps its --memory as the share arrives, whatever the sender
// planned: the slot refuses once its share outgrows what its memory
// leaves over the placement window, the refusal comes up to the sender
// naming the slot and the bytes, and no slot keeps anything.
TEST(NodeHost, AShareThatOutgrowsItsMemoryIsRefusedAsItArrives) {
  auto loaded = LoadSceneFile(::treeray::testing::ScenePath("bunny.json"));
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Scene scene = *loaded;
  Recenter(scene, scene.camera.position);
  ElementBatchWriter writer;
  for (ElementId id = 0; id < scene.elements.size(); ++id) writer.Add(id, scene.elements[id]);
  const wire::ElementBatch elements = writer.Take();
  constexpr Slot n = 3;
  auto nodes = InProcessNodes::Start(n, 1, /*memory_bytes=*/4 << 20);
  ASSERT_TRUE(nodes.ok()) << nodes.status();
  (*nodes)->TrustCoordinator(kKey);
  auto stubs =
      ConfiguredTree(**nodes, scene, n, IntervalTree::DefaultCapacity(scene.elements.size(), n));
  wire::PlaceReply reply;
  const grpc::Status st = Place(*stubs[0], elements, &reply);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  EXPECT_NE(st.error_message().find(": place: does not fit"), std::string::npos)
      << st.error_message();
  EXPECT_NE(st.error_message().find("bytes short"), std::string::npos) << st.error_message();
  for (Slot k = 1; k <= n; ++k) {
    grpc::ClientContext ctx;
    wire::NodeStatus status;
    ASSERT_TRUE(stubs[k - 1]->GetStatus(&ctx, wire::Empty(), &status).ok());
    EXPECT_EQ(status.elements(), 0u) << "slot " << k;
  }
}

// One in-process node and a one-sphere scene to configure it with.
struct OneSphereNode {
  absl::StatusOr<Scene> scene = ::treeray::testing::SceneFromJson(R"({"image": {"width": 8,
    "height": 8}, "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "vfov_deg": 40},
    "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1}]})");
  absl::StatusOr<std::unique_ptr<InProcessNodes>> nodes = StartNodes(1);
  std::unique_ptr<wire::NodeService::Stub> stub =
      nodes.ok() ? wire::NodeService::NewStub((*nodes)->channels()(InProcessNodes::Address(1)))
                 : nullptr;
  // Configure as slot `slot` of a one-slot tree, with the coordinator's key.
  grpc::Status Configure(Slot slot) {
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    wire::Empty empty;
    return stub->Configure(&ctx, Config(*scene, slot, 1, 1), &empty);
  }
};

TEST(NodeHost, BadElementsAreRejectedNamingSlotAndElement) {
  OneSphereNode node;
  ASSERT_TRUE(node.scene.ok()) << node.scene.status();
  ASSERT_TRUE(node.nodes.ok());
  auto& scene = node.scene;
  auto& stub = node.stub;
  {
    const grpc::Status st = node.Configure(2);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("slot 2 of 1"), std::string::npos) << st.error_message();
  }
  ASSERT_TRUE(node.Configure(1).ok());
  wire::Empty empty;
  auto batch_of = [](ElementId id, Element e) {
    ElementBatchWriter w;
    w.Add(id, e);
    return w.Take();
  };
  Element nan = scene->elements[0];
  nan.v[0].y = NAN;
  wire::PlaceReply reply;
  grpc::Status st = Place(*stub, batch_of(0, nan), &reply);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("slot 1"), std::string::npos) << st.error_message();
  EXPECT_NE(st.error_message().find("element 0"), std::string::npos) << st.error_message();
  st = Place(*stub, batch_of(5, scene->elements[0]), &reply);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("out of range"), std::string::npos) << st.error_message();
  // A record cut short anywhere is refused, naming the record.
  const wire::ElementBatch whole = batch_of(0, scene->elements[0]);
  for (size_t cut = 1; cut < whole.records().size(); ++cut) {
    wire::ElementBatch short_batch = whole;
    short_batch.mutable_records()->resize(cut);
    st = Place(*stub, short_batch, &reply);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << cut;
    EXPECT_NE(st.error_message().find("truncated"), std::string::npos) << st.error_message();
  }
  // A frame cannot start on a node that holds no scene.
  grpc::ClientContext fctx;
  wire::FrameSetup setup;
  st = stub->StartFrame(&fctx, setup, &empty);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << st.error_message();
}

// Frame 1 of `scene` on a tree of one slot whose C box is `box`.
wire::FrameSetup OneSlotFrame(const Scene& scene, const Box& box) {
  FrameSettings settings;
  settings.image = scene.image;
  settings.camera = scene.camera;
  settings.render = scene.render;
  wire::FrameSetup setup;
  setup.set_frame(1);
  ToWire(settings, *setup.mutable_settings());
  setup.set_camera_slot(1);
  ToWire(box, *setup.add_c_boxes());
  setup.set_element_count(static_cast<uint32_t>(scene.elements.size()));
  return setup;
}

// A raw client sending textures: only what the slot's elements use and it
// lacks is taken, in order and of the size it says, and a frame cannot
// start while one it uses is missing.
TEST(NodeHost, TexturesAreTakenOnlyAsTheSlotNeedsThem) {
  auto scene = ::treeray::testing::SceneFromJson(
      R"({"image": {"width": 8, "height": 8}, "camera": {"position": [0, 2, 5], "look_at": [0, 0, 0], "vfov_deg": 40},
          "objects": [{"type": "gltf", "file": "meshes/tiles.gltf"}]})",
      ::treeray::testing::SceneDir());
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_EQ(scene->textures.size(), 3u);
  auto nodes = StartNodes(1);
  ASSERT_TRUE(nodes.ok());
  auto stub = wire::NodeService::NewStub((*nodes)->channels()(InProcessNodes::Address(1)));
  {
    wire::NodeConfig bad = Config(*scene, 1, 1, scene->elements.size());
    bad.set_texture_count(2);  // a material names texture 2
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    wire::Empty empty;
    const grpc::Status st = stub->Configure(&ctx, bad, &empty);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("texture 2 out of range"), std::string::npos)
        << st.error_message();
  }
  auto stubs = ConfiguredTree(**nodes, *scene, 1, scene->elements.size());
  ElementBatchWriter w;
  for (ElementId id = 0; id < scene->elements.size(); ++id) w.Add(id, scene->elements[id]);
  wire::PlaceReply placed;
  ASSERT_TRUE(Place(*stubs[0], w.Take(), &placed).ok());
  auto start_frame = [&] {
    const wire::FrameSetup setup = OneSlotFrame(*scene, scene->Bounds());
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    wire::Empty empty;
    return stub->StartFrame(&ctx, setup, &empty);
  };
  {
    const grpc::Status st = start_frame();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(st.error_message().find("texture 0 is used by this slot's elements and was not sent"),
              std::string::npos)
        << st.error_message();
  }

  auto need = [&](uint64_t version, bool key, wire::TextureNeeds* out) {
    grpc::ClientContext ctx;
    if (key) AddClusterKey(ctx, kKey);
    wire::TextureQuery q;
    q.set_scene_version(version);
    return stub->NeedTextures(&ctx, q, out);
  };
  wire::TextureNeeds needs;
  EXPECT_FALSE(need(1, false, &needs).ok());  // not the coordinator
  EXPECT_EQ(need(2, true, &needs).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  ASSERT_TRUE(need(1, true, &needs).ok());
  ASSERT_EQ(needs.missing_size(), 3);
  EXPECT_EQ(needs.held_bytes(), 0u);

  auto put = [&](const std::vector<wire::TextureChunk>& chunks) {
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    wire::TextureNeeds reply;
    auto writer = stub->PutTextures(&ctx, &reply);
    for (const wire::TextureChunk& c : chunks) writer->Write(c);
    writer->WritesDone();
    grpc::Status st = writer->Finish();
    return std::pair{st, reply};
  };
  auto chunk = [](uint32_t id, uint32_t w, uint32_t h, uint64_t offset, size_t bytes) {
    wire::TextureChunk c;
    c.set_scene_version(1);
    c.set_id(id);
    c.set_width(w);
    c.set_height(h);
    c.set_offset(offset);
    c.set_texels(std::string(bytes, '\x40'));
    return c;
  };
  auto refused = [&](const std::vector<wire::TextureChunk>& chunks, const std::string& why) {
    const auto [st, reply] = put(chunks);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << why;
    EXPECT_NE(st.error_message().find(why), std::string::npos) << st.error_message();
  };
  refused({chunk(7, 1, 1, 0, 3)}, "texture 7: not one this slot's elements use and lack");
  refused({chunk(0, 1u << 15, 1u << 15, 0, 3)}, "texels; 1 to 67108864 are allowed");
  refused({chunk(0, 16, 16, 0, 769)}, "more than its 768 bytes");
  refused({chunk(0, 16, 16, 0, 700)}, "texture 0: cut short");
  refused({chunk(0, 16, 16, 0, 300), chunk(0, 16, 16, 301, 468)}, "piece at 301 out of order");
  wire::TextureChunk wrap = chunk(0, 16, 16, 0, 768);
  wrap.set_wrap_u(static_cast<wire::TextureWrap>(9));
  refused({wrap}, "unknown wrap mode");
  EXPECT_EQ((*nodes)->host(1).slot().textures().held(), 0u);  // nothing kept of the above

  // What the coordinator sends: each in pieces, each as big as it says.
  std::vector<wire::TextureChunk> good;
  for (int k = 0; k < needs.missing_size(); ++k) {
    const Texture& t = *scene->textures[needs.missing(k)];
    const size_t half = t.texels.size() / 2;
    good.push_back(chunk(needs.missing(k), t.width, t.height, 0, half));
    good.push_back(chunk(needs.missing(k), t.width, t.height, half, t.texels.size() - half));
  }
  const auto [st, reply] = put(good);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(reply.held(), 3u);
  EXPECT_EQ(reply.held_bytes(), 2 * 768u + 48u);
  // Held now: asked again, the slot lacks nothing, and a second copy is refused.
  ASSERT_TRUE(need(1, true, &needs).ok());
  EXPECT_EQ(needs.missing_size(), 0);
  refused({chunk(0, 16, 16, 0, 768)}, "not one this slot's elements use and lack");
  EXPECT_TRUE(start_frame().ok());
}

// A raw client's frame setup whose shares of the primaries are not one
// finite, non-negative share per slot with a positive sum is refused,
// naming the field, and starts no frame; good shares start one.
TEST(NodeHost, AFrameSetupWithBadIssueSharesIsRefused) {
  OneSphereNode node;
  ASSERT_TRUE(node.scene.ok()) << node.scene.status();
  ASSERT_TRUE(node.nodes.ok());
  auto& scene = node.scene;
  auto& stub = node.stub;
  ASSERT_TRUE(node.Configure(1).ok());
  ElementBatchWriter w;
  w.Add(0, scene->elements[0]);
  wire::PlaceReply reply;
  ASSERT_TRUE(Place(*stub, w.Take(), &reply).ok());
  const wire::FrameSetup setup = OneSlotFrame(*scene, PaddedBox(scene->elements[0].Bounds()));
  auto start = [&](std::vector<double> shares) {
    wire::FrameSetup s = setup;
    for (double x : shares) s.add_issue_shares(x);
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    wire::Empty empty;
    return stub->StartFrame(&ctx, s, &empty);
  };
  for (const std::vector<double>& bad :
       {std::vector<double>{0.5, 0.5}, {NAN}, {-1.0}, {0.0}, {INFINITY}}) {
    const grpc::Status st = start(bad);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
    EXPECT_NE(st.error_message().find("issue_shares"), std::string::npos) << st.error_message();
  }
  const grpc::Status good = start({1.0});
  EXPECT_TRUE(good.ok()) << good.error_message();
}

// A placement stream that ends short of the configured count, or that its
// sender cancels part-way (the coordinator's parse failed), places
// nothing: no slot of the tree holds a part of a scene.
TEST(NodeHost, ShortOrCancelledPlacementPlacesNothing) {
  auto loaded = LoadSceneFile(::treeray::testing::ScenePath("bunny.json"));
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  Scene scene = *loaded;
  const Slot n = 3;
  auto nodes = StartNodes(n);
  ASSERT_TRUE(nodes.ok()) << nodes.status();
  const auto stubs =
      ConfiguredTree(**nodes, scene, n, IntervalTree::DefaultCapacity(scene.elements.size(), n));
  auto holds_nothing = [&] {
    for (Slot k = 1; k <= n; ++k) {
      grpc::ClientContext ctx;
      wire::NodeStatus status;
      EXPECT_TRUE(stubs[k - 1]->GetStatus(&ctx, wire::Empty(), &status).ok());
      EXPECT_EQ(status.elements(), 0u) << "slot " << k;
    }
  };
  ElementBatchWriter half;
  for (ElementId id = 0; id < scene.elements.size() / 2; ++id) half.Add(id, scene.elements[id]);
  const wire::ElementBatch first_half = half.Take();
  wire::PlaceReply reply;
  grpc::Status st = Place(*stubs[0], first_half, &reply);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << st.error_message();
  EXPECT_NE(st.error_message().find("nothing placed"), std::string::npos) << st.error_message();
  holds_nothing();
  {
    grpc::ClientContext ctx;
    AddClusterKey(ctx, kKey);
    auto writer = stubs[0]->Place(&ctx, &reply);
    ASSERT_TRUE(writer->Write(first_half));
    ctx.TryCancel();
    st = writer->Finish();
    EXPECT_FALSE(st.ok());
  }
  // The handler may still be finishing its read: give it a moment, bounded.
  for (int i = 0; i < 50; ++i) {
    grpc::ClientContext ctx;
    wire::NodeStatus status;
    ASSERT_TRUE(stubs[0]->GetStatus(&ctx, wire::Empty(), &status).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  holds_nothing();
}

// Configure and Place change a slot's share: without the key of the
// coordinator the node serves (a stray or hostile call) they are refused,
// and before the node knows any key, every one is.
TEST(NodeHost, ConfigureAndPlaceNeedTheCoordinatorsKey) {
  auto scene = ::treeray::testing::SceneFromJson(R"({"image": {"width": 8, "height": 8},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "vfov_deg": 40},
    "objects": [{"type": "sphere", "center": [0, 0, -3], "radius": 1}]})");
  ASSERT_TRUE(scene.ok()) << scene.status();
  auto nodes = InProcessNodes::Start(1, 1);
  ASSERT_TRUE(nodes.ok());
  auto stub = wire::NodeService::NewStub((*nodes)->channels()(InProcessNodes::Address(1)));
  auto configure = [&](std::optional<uint64_t> key) {
    grpc::ClientContext ctx;
    if (key) AddClusterKey(ctx, *key);
    wire::Empty empty;
    return stub->Configure(&ctx, Config(*scene, 1, 1, 1), &empty);
  };
  EXPECT_EQ(configure(kKey).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);  // not registered yet
  (*nodes)->TrustCoordinator(kKey);
  EXPECT_EQ(configure(std::nullopt).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(configure(kKey + 1).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  ASSERT_TRUE(configure(kKey).ok());
  ElementBatchWriter w;
  w.Add(0, scene->elements[0]);
  const wire::ElementBatch batch = w.Take();
  wire::PlaceReply reply;
  {
    grpc::ClientContext ctx;  // no key
    auto writer = stub->Place(&ctx, &reply);
    writer->Write(batch);
    writer->WritesDone();
    const grpc::Status st = writer->Finish();
    EXPECT_EQ(st.error_code(), grpc::StatusCode::PERMISSION_DENIED) << st.error_message();
  }
  // The refused call took no claim: the coordinator's own placement goes on.
  EXPECT_TRUE(Place(*stub, batch, &reply).ok());
  // Copies sent down the tree need the key too, and a set that is not an
  // ancestor's, or a stream with no revision, is refused.
  auto copies = [&](std::optional<uint64_t> key, std::vector<wire::CopyBatch> batches) {
    grpc::ClientContext ctx;
    if (key) AddClusterKey(ctx, *key);
    wire::CopyReply copy_reply;
    auto writer = stub->TakeCopies(&ctx, &copy_reply);
    for (const wire::CopyBatch& b : batches) writer->Write(b);
    writer->WritesDone();
    return writer->Finish();
  };
  wire::CopyBatch head;
  head.set_revision(7);
  EXPECT_EQ(copies(std::nullopt, {head}).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(copies(kKey, {}).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  wire::CopyBatch own = head;
  own.set_of_slot(1);  // the root's own set, sent to the root
  *own.mutable_elements() = batch;
  const grpc::Status not_ancestor = copies(kKey, {head, own});
  EXPECT_EQ(not_ancestor.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(not_ancestor.error_message().find("not an ancestor"), std::string::npos)
      << not_ancestor.error_message();
  EXPECT_TRUE(copies(kKey, {head}).ok());  // the root of a tree of one: nothing to hold
  // A whole scene's copies may hold any slot's set, its own too, but only
  // of slots in the tree.
  wire::CopyBatch whole = head;
  whole.set_whole_scene(true);
  EXPECT_TRUE(copies(kKey, {whole, own}).ok());
  wire::CopyBatch beyond = own;
  beyond.set_of_slot(2);
  const grpc::Status not_in_tree = copies(kKey, {whole, beyond});
  EXPECT_EQ(not_in_tree.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(not_in_tree.error_message().find("slot 2, which is not in the tree"), std::string::npos)
      << not_in_tree.error_message();
  // Its own set read out, with the key only, in batches of the revision.
  auto read_set = [&](std::optional<uint64_t> key, std::vector<wire::CopyBatch>* got) {
    grpc::ClientContext ctx;
    if (key) AddClusterKey(ctx, *key);
    wire::SetRequest request;
    request.set_revision(9);
    auto reader = stub->ReadSet(&ctx, request);
    wire::CopyBatch b;
    while (reader->Read(&b)) got->push_back(b);
    return reader->Finish();
  };
  std::vector<wire::CopyBatch> got;
  EXPECT_EQ(read_set(std::nullopt, &got).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_TRUE(got.empty());
  ASSERT_TRUE(read_set(kKey, &got).ok());
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0].revision(), 9u);
  EXPECT_EQ(got[0].of_slot(), 1u);
  EXPECT_EQ(got[0].elements().count(), 1u);
}

}  // namespace
}  // namespace treeray
