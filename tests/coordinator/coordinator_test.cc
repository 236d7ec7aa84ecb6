#include "coordinator/coordinator.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "cluster/frame_stats.h"
#include "common/scene_loader.h"
#include "coordinator/embedded_cluster.h"
#include "node/frame_tracer.h"
#include "tests/testing/test_support.h"

namespace treeray {
namespace {

// A node's own code reaches the coordinator's caller (INVALID_ARGUMENT
// stays bad input, exit 2 at the CLI); only transport failures say the
// node is unreachable. The slot and the step are named either way.
TEST(NodeStepError, KeepsTheNodesCodeAndNamesTheSlot) {
  const absl::Status bad =
      NodeStepError("slot 3 (127.0.0.1:7003)", "place",
                    grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "element 9: NaN"));
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.message(), "slot 3 (127.0.0.1:7003): place: element 9: NaN");
  const absl::Status gone = NodeStepError(
      "slot 4 (h:1)", "poll", grpc::Status(grpc::StatusCode::UNAVAILABLE, "connection refused"));
  EXPECT_EQ(gone.code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(gone.message().find("slot 4 (h:1) is unreachable"), std::string::npos) << gone;
  EXPECT_EQ(
      NodeStepError("s", "collect", grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no scene"))
          .code(),
      absl::StatusCode::kFailedPrecondition);
}

// The camera issues primaries only while fewer than kMaxInFlight packets
// are in flight in the cluster: a frame of 524,288 primaries over 7 slots
// drives it into that limit, and the count stays at it. In a diffuse scene
// lit by one light a primary's only child is its shadow ray, which takes
// its place in flight, so only the primaries' issue granularity (64 pixels
// x 2 samples a run, per worker) and the polls' own skew may add to the
// limit. The skew is the larger: each poll sums seven nodes' counts read
// one after another, and a packet that moves meanwhile may count twice;
// with ctest running two tests at once beside a build it reached 4,893
// (7.5 %), so 1/8 of the limit is allowed.
TEST(Admission, TheCameraHoldsItsInFlightLimit) {
  std::string objects;
  for (int i = 0; i < 64; ++i)
    absl::StrAppend(&objects, i ? ", " : "", R"({"type": "sphere", "radius": 0.4, "center": [)",
                    (i % 8) - 3.5, ", ", (i / 8) - 3.5, ", -8]}");
  auto scene =
      ::treeray::testing::SceneFromJson(absl::StrCat(R"({"image": {"width": 512, "height": 512},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "vfov_deg": 60},
    "render": {"spp": 2, "background": [0.2, 0.2, 0.2]},
    "lights": [{"type": "point", "position": [2, 3, 2], "color": [1, 1, 1]}],
    "objects": [)",
                                                     objects, "]}"));
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderOptions o;
  o.nodes = 7;
  o.threads = 2;
  o.whole_copy_bytes = 0;  // with the whole scene at every slot no packet travels
  auto r = RenderFrame(*scene, o);
  ASSERT_TRUE(r.ok()) << r.status();
  const uint64_t limit = FrameTracer::kMaxInFlight;
  std::printf("peak in flight %llu of limit %llu\n",
              static_cast<unsigned long long>(r->stats.peak_in_flight),
              static_cast<unsigned long long>(limit));
  if (!::treeray::testing::kSanitized) {  // a sanitizer's pace need not fill the cluster
    EXPECT_GE(r->stats.peak_in_flight, limit / 2)
        << "the frame never came near the limit: the test shows nothing";
  }
  EXPECT_LE(r->stats.peak_in_flight, limit + limit / 8) << "the camera issued past its limit";
}

// Each slot's CPU is its own threads' (workers, stream callbacks, frame
// start and film): in an embedded frame, where the slots share one
// process, they add up to the process's CPU within 10 %, and the busiest
// slot bounds the modelled speedup. What is left over is the in-process
// transport's and the coordinator's polls, which no slot does.
TEST(SlotCpu, AddsUpToTheProcessInAnEmbeddedFrame) {
  auto scene = LoadSceneFile(::treeray::testing::ScenePath("cornell.json"));
  ASSERT_TRUE(scene.ok()) << scene.status();
  scene->image.width = 240;
  scene->image.height = 180;
  scene->render.spp = 4;
  for (int nodes : {1, 7}) {
    RenderOptions o;
    o.nodes = nodes;
    o.threads = 2;
    auto r = RenderFrame(*scene, o);
    ASSERT_TRUE(r.ok()) << r.status();
    const double sum = SlotCpuSum(r->stats), process = r->stats.cpu_seconds;
    std::printf(
        "N = %d: slots' CPU %.3f s, process %.3f s (%.3f), busiest slot %.3f s, "
        "modelled speedup %.2f\n",
        nodes, sum, process, sum / process, SlotCpuMax(r->stats), ModelledSpeedup(r->stats));
    ASSERT_EQ(r->stats.per_slot.size(), static_cast<size_t>(nodes));
    for (const SlotCounters& s : r->stats.per_slot) EXPECT_GT(s.slot_cpu_seconds, 0);
    EXPECT_GE(ModelledSpeedup(r->stats), 1.0);
    EXPECT_LE(ModelledSpeedup(r->stats), nodes + 1e-9);
    if (!::treeray::testing::kSanitized) {  // instrumentation weighs on gRPC's threads unevenly
      EXPECT_GT(sum, 0.9 * process) << "nodes " << nodes;
      EXPECT_LT(sum, 1.1 * process) << "nodes " << nodes;
    }
  }
}

}  // namespace
}  // namespace treeray
