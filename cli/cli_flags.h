// The treeray CLI's flags (one definition each, cli_flags.cc), the checks
// every subcommand shares (one for the embedded and the remote path), and
// how a failure becomes an exit code.
#pragma once

#include <cstdint>
#include <string>

#include "absl/flags/declare.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "cli/remote_client.h"
#include "coordinator/frame_request.h"

ABSL_DECLARE_FLAG(std::string, o);
ABSL_DECLARE_FLAG(std::string, output);
ABSL_DECLARE_FLAG(int, width);
ABSL_DECLARE_FLAG(int, height);
ABSL_DECLARE_FLAG(int, spp);
ABSL_DECLARE_FLAG(int, threads);
ABSL_DECLARE_FLAG(int, tiles);
ABSL_DECLARE_FLAG(int, passes);
ABSL_DECLARE_FLAG(std::string, stats);
ABSL_DECLARE_FLAG(std::string, mode);
ABSL_DECLARE_FLAG(int, nodes);
ABSL_DECLARE_FLAG(std::string, capacity);
ABSL_DECLARE_FLAG(bool, copies);
ABSL_DECLARE_FLAG(bool, whole_copies);
ABSL_DECLARE_FLAG(int, balance_rounds);
ABSL_DECLARE_FLAG(bool, spread_primaries);
ABSL_DECLARE_FLAG(std::string, coordinator);
ABSL_DECLARE_FLAG(absl::Duration, wait_for_node);
ABSL_DECLARE_FLAG(int, edits);
ABSL_DECLARE_FLAG(uint32_t, seed);
ABSL_DECLARE_FLAG(bool, json);
ABSL_DECLARE_FLAG(bool, check);

namespace treeray {

// Exit codes: 2 for bad input (scene, flags), 1 for anything else.
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitFailure = 1;

// Prints the error and says which exit code it is.
int Fail(const absl::Status& st);

// -o, or --output.
std::string OutputFlag();

// --width, --height, --spp (0 = the scene's; else within the scene
// format's ranges), --passes, --tiles and --mode, checked once for every
// path: a frame request without callbacks.
absl::StatusOr<FrameRequest> FrameFlags();
// --threads (>= 0).
absl::StatusOr<int> ThreadsFlag();
// --nodes for a tree in this process: 1..4095 (default `fallback`).
absl::StatusOr<int> EmbeddedNodesFlag(int fallback);
// "1000" is 1000 elements; "64MiB" is as many elements as fit in 64 MiB of
// a node's element records (sizeof(Element) bytes each).
absl::StatusOr<uint64_t> ParseCapacity(const std::string& text);
// The coordinator of --coordinator, reached with the TLS and token flags.
absl::StatusOr<RemoteCluster> RemoteFromFlags();

}  // namespace treeray
