// The flags every binary takes to secure its gRPC ports and channels
// (--tls-cert, --tls-key, --tls-ca) and to authenticate (--token-file),
// read once in main.
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "cluster/transport.h"

namespace treeray {

// `daemon`: a node or coordinator (all three TLS files or none).
absl::StatusOr<Transport> TransportFromFlags(bool daemon);
// The token from --token-file, else from the environment variable
// `env` when given (the CLI's TREERAY_TOKEN); empty when neither is set.
absl::StatusOr<std::string> TokenFromFlags(const char* env = nullptr);

}  // namespace treeray
