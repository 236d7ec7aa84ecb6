#include "cluster/packets.h"

#include "absl/strings/str_cat.h"

namespace treeray {

const char* RecursionModeName(RecursionMode m) {
  return m == RecursionMode::kAccumulate ? "accumulate" : "return";
}

absl::StatusOr<RecursionMode> ParseRecursionMode(const std::string& s) {
  if (s == "accumulate") return RecursionMode::kAccumulate;
  if (s == "return") return RecursionMode::kReturn;
  return absl::InvalidArgumentError(absl::StrCat("--mode: '", s, "' is not accumulate or return"));
}

}  // namespace treeray
