#include "coordinator/coordinator.h"

#include <gtest/gtest.h>

namespace treeray {
namespace {

// A node's own code reaches the coordinator's caller (INVALID_ARGUMENT
// stays bad input, exit 2 at the CLI); only transport failures say the
// node is unreachable. The slot and the step are named either way.
TEST(NodeStepError, KeepsTheNodesCodeAndNamesTheSlot) {
  const absl::Status bad = NodeStepError("slot 3 (127.0.0.1:7003)", "place",
                                         grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "element 9: NaN"));
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.message(), "slot 3 (127.0.0.1:7003): place: element 9: NaN");
  const absl::Status gone =
      NodeStepError("slot 4 (h:1)", "poll", grpc::Status(grpc::StatusCode::UNAVAILABLE, "connection refused"));
  EXPECT_EQ(gone.code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(gone.message().find("slot 4 (h:1) is unreachable"), std::string::npos) << gone;
  EXPECT_EQ(NodeStepError("s", "collect", grpc::Status(grpc::StatusCode::FAILED_PRECONDITION, "no scene")).code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace treeray
