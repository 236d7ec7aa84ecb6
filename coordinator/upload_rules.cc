#include "coordinator/upload_rules.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace treeray {

absl::Status CheckUploadName(absl::string_view name) {
  if (name.empty()) return absl::InvalidArgumentError("an empty file name");
  if (name.size() > kMaxUploadNameBytes)
    return absl::InvalidArgumentError(
        absl::StrCat("a file name of ", name.size(), " bytes (at most ", kMaxUploadNameBytes, ")"));
  if (name.find('\0') != absl::string_view::npos)
    return absl::InvalidArgumentError("a file name with a NUL byte");
  if (name.front() == '/')
    return absl::InvalidArgumentError(
        "an absolute path: a scene sent to a coordinator names its meshes relative to its own "
        "folder");
  for (absl::string_view part : absl::StrSplit(name, '/'))
    if (part == "..")
      return absl::InvalidArgumentError(
          "a path with \"..\": a scene sent to a coordinator names its meshes inside its own "
          "folder");
  return absl::OkStatus();
}

std::string QuotedName(absl::string_view name) {
  constexpr size_t kShown = 80;
  if (name.size() <= kShown) return absl::StrCat("\"", name, "\"");
  return absl::StrCat("\"", name.substr(0, kShown), "...\" (", name.size(), " bytes)");
}

}  // namespace treeray
