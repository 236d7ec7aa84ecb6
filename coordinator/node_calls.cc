#include "coordinator/node_calls.h"

#include <random>

#include "absl/strings/str_cat.h"
#include "cluster/grpc_status.h"

namespace treeray {

std::unique_ptr<grpc::ClientContext> CallContext(absl::Duration deadline) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(absl::ToChronoTime(absl::Now() + deadline));
  return ctx;
}

std::vector<std::unique_ptr<grpc::ClientContext>> CallContexts(size_t count,
                                                               absl::Duration deadline) {
  std::vector<std::unique_ptr<grpc::ClientContext>> out;
  for (size_t i = 0; i < count; ++i) out.push_back(CallContext(deadline));
  return out;
}

uint64_t RandomKey() {
  std::random_device random;
  uint64_t key = 0;
  do key = (uint64_t{random()} << 32) ^ random();
  while (key == 0);
  return key;
}

absl::Status NodeStepError(const std::string& where, const std::string& step,
                           const grpc::Status& st) {
  const absl::StatusCode code = ToAbsl(st).code();
  if (code == absl::StatusCode::kUnavailable || code == absl::StatusCode::kDeadlineExceeded)
    return absl::UnavailableError(
        absl::StrCat(where, " is unreachable (", step, "): ", st.error_message()));
  return absl::Status(code, absl::StrCat(where, ": ", step, ": ", st.error_message()));
}

}  // namespace treeray
