#include "cli/cli_flags.h"

#include <cstdio>
#include <cstring>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "cluster/transport_flags.h"
#include "common/element.h"

ABSL_FLAG(std::string, o, "", "output image (.png, .jpg, .exr, .pfm)");
ABSL_FLAG(std::string, output, "", "same as -o");
ABSL_FLAG(int, width, 0, "override image.width");
ABSL_FLAG(int, height, 0, "override image.height");
ABSL_FLAG(int, spp, 0, "override render.spp");
ABSL_FLAG(int, threads, 0, "worker threads (0 = all cores)");
ABSL_FLAG(int, tiles, 1,
          "render each pass in this many strips of rows, one after another, writing -o after each "
          "so the frame "
          "fills in; the image stays bit-identical");
ABSL_FLAG(int, passes, 1,
          "render spp in this many passes, writing -o after each with the previous pass's "
          "estimated error "
          "(RMSE against the pass after it); the last image equals a one-pass render bit for bit");
ABSL_FLAG(std::string, stats, "", "write run statistics as JSON to this file");
ABSL_FLAG(std::string, mode, "accumulate", "recursion mode: accumulate or return");
ABSL_FLAG(bool, spread_primaries, true,
          "embedded N > 1: every slot issues camera rays, pixel runs dealt in turn, instead of "
          "the camera's slot alone (false: only to measure what it saves)");
ABSL_FLAG(bool, copies, true,
          "embedded N > 1: send small upper slots' elements down the tree as read-only copies, "
          "so rays test them where they are (false: only to measure what they save)");
ABSL_FLAG(bool, whole_copies, true,
          "embedded N > 1, with --copies: a scene whose elements take at most 10 MiB goes whole "
          "to every slot, so rays meet no other slot (false: ancestors' sets only)");
ABSL_FLAG(int, balance_rounds, 0,
          "embedded N > 1: up to this many 1-spp probe frames before the frame, each placing the "
          "scene again with boundaries weighed by its per-slot CPU when that spreads the work "
          "better (0..16; images do not change); with --coordinator, > 0 asks the cluster to do "
          "so after this frame, for the frames after it");
ABSL_FLAG(int, nodes, 0,
          "slots (nodes) of the tree to spread the scene over; 0 = the default: 1 for render (one "
          "machine's "
          "cores are used best by one slot), 7 for tree");
ABSL_FLAG(
    std::string, capacity, "0",
    "tree: what a node holds before it balances: an element count, or bytes with a B/KiB/MiB/GiB "
    "suffix (0 = ceil(E/N) elements)");
ABSL_FLAG(std::string, coordinator, "",
          "render/status: HOST:PORT of a running treeray-coordinator; render uploads the scene and "
          "its meshes "
          "there instead of running the cluster in this process");
ABSL_FLAG(absl::Duration, wait_for_node, absl::ZeroDuration(),
          "render --coordinator: how long a frame that lost a node waits for a spare or for the "
          "node to return "
          "(0 = the coordinator's --wait-for-node, 30 s by default)");
ABSL_FLAG(int, edits, 0, "tree: random edits to apply first");
ABSL_FLAG(uint32_t, seed, 1, "tree: seed for --edits");
ABSL_FLAG(bool, json, false, "tree: print one JSON object");
ABSL_FLAG(bool, check, false,
          "status: also check every invariant of the tree the nodes hold (the interval rules on "
          "true hulls, "
          "stored summaries, each element once); exit 1 when one fails");

namespace treeray {

int Fail(const absl::Status& st) {
  std::fprintf(stderr, "treeray: error: %s\n", std::string(st.message()).c_str());
  const bool bad_input = st.code() == absl::StatusCode::kInvalidArgument ||
                         st.code() == absl::StatusCode::kNotFound ||
                         st.code() == absl::StatusCode::kOutOfRange;
  return bad_input ? kExitBadInput : kExitFailure;
}

std::string OutputFlag() {
  std::string out = absl::GetFlag(FLAGS_o);
  return out.empty() ? absl::GetFlag(FLAGS_output) : out;
}

namespace {

// 0 (the scene's) or lo..hi.
absl::Status CheckOverride(const char* name, int v, int lo, int hi) {
  if (v != 0 && (v < lo || v > hi))
    return absl::InvalidArgumentError(
        absl::StrCat("--", name, ": ", v, " out of range ", lo, "..", hi));
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<FrameRequest> FrameFlags() {
  FrameRequest request;
  request.width = absl::GetFlag(FLAGS_width);
  request.height = absl::GetFlag(FLAGS_height);
  request.spp = absl::GetFlag(FLAGS_spp);
  // The scene format's ranges (SCENE_FORMAT.md, "image" and "render").
  if (auto st = CheckOverride("width", request.width, 1, 16384); !st.ok()) return st;
  if (auto st = CheckOverride("height", request.height, 1, 16384); !st.ok()) return st;
  if (auto st = CheckOverride("spp", request.spp, 1, 65536); !st.ok()) return st;
  request.passes = absl::GetFlag(FLAGS_passes);
  request.tiles = absl::GetFlag(FLAGS_tiles);
  if (request.passes < 1 || request.passes > 65536)
    return absl::InvalidArgumentError(
        absl::StrCat("--passes: ", request.passes, " out of range 1..65536"));
  if (request.tiles < 1 || request.tiles > 65536)
    return absl::InvalidArgumentError(
        absl::StrCat("--tiles: ", request.tiles, " out of range 1..65536"));
  auto mode = ParseRecursionMode(absl::GetFlag(FLAGS_mode));
  if (!mode.ok()) return mode.status();
  request.mode = *mode;
  return request;
}

absl::StatusOr<int> ThreadsFlag() {
  const int threads = absl::GetFlag(FLAGS_threads);
  if (threads < 0) return absl::InvalidArgumentError("--threads: must be >= 0");
  return threads;
}

absl::StatusOr<int> EmbeddedNodesFlag(int fallback) {
  const int nodes = absl::GetFlag(FLAGS_nodes);
  if (nodes < 0) return absl::InvalidArgumentError("--nodes: must be >= 1");
  // Each slot is a node host with its own workers and in-process server;
  // the ray streams run on gRPC's callback threads, so slots cost no
  // thread per stream. Routes carry slots as 16-bit numbers.
  if (nodes > 4095)
    return absl::InvalidArgumentError(
        "--nodes: at most 4095 in one process; run larger trees as daemons");
  return nodes > 0 ? nodes : fallback;
}

// "1000" is 1000 elements; "64MiB" is as many elements as fit in 64 MiB of
// a node's element records (sizeof(Element) bytes each).
absl::StatusOr<uint64_t> ParseCapacity(const std::string& text) {
  static const std::pair<const char*, uint64_t> kUnits[] = {
      {"GiB", 1ull << 30}, {"MiB", 1ull << 20}, {"KiB", 1ull << 10}, {"B", 1}};
  for (const auto& [suffix, scale] : kUnits) {
    if (!absl::EndsWith(text, suffix)) continue;
    uint64_t n = 0;
    if (!absl::SimpleAtoi(text.substr(0, text.size() - std::strlen(suffix)), &n) || n == 0)
      return absl::InvalidArgumentError(
          absl::StrCat("--capacity: '", text, "' is not a positive byte size"));
    return std::max<uint64_t>(1, n * scale / sizeof(Element));
  }
  uint64_t n = 0;
  if (!absl::SimpleAtoi(text, &n))
    return absl::InvalidArgumentError(
        absl::StrCat("--capacity: '", text, "' is not an element count or byte size"));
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

}  // namespace treeray
