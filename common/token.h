// The cluster's shared token (--token-file): read from its file, compared
// in constant time, and found in an HTTP Authorization header.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace treeray {

// The token from FILE (its first line, without trailing white space);
// errors name `flag`.
absl::StatusOr<std::string> ReadToken(const std::string& file, const std::string& flag);
// Equal, in time that does not depend on where they differ.
bool SameToken(absl::string_view a, absl::string_view b);
// Whether an Authorization header gives `token`: "Bearer TOKEN" (what
// gRPC clients and Prometheus send) or "Basic" with TOKEN as the password
// (what a browser asks its user for).
bool AuthorizationCarries(absl::string_view header, absl::string_view token);

}  // namespace treeray
