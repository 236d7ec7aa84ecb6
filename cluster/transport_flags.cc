#include "cluster/transport_flags.h"

#include <cstdlib>

#include "absl/flags/flag.h"

ABSL_FLAG(std::string, tls_cert, "",
          "PEM certificate of this process: with --tls-key and --tls-ca every gRPC port and "
          "channel is TLS, and "
          "daemons show it to each other (mTLS)");
ABSL_FLAG(std::string, tls_key, "", "PEM private key of --tls-cert");
ABSL_FLAG(std::string, tls_ca, "",
          "PEM certificate of the authority every peer's certificate must be signed by (a CLI may "
          "give it alone)");
ABSL_FLAG(std::string, token_file, "",
          "file whose first line is the cluster's token: the coordinator asks every client for it; "
          "the CLI and "
          "nodes send it (the CLI also reads TREERAY_TOKEN)");

namespace treeray {

absl::StatusOr<Transport> TransportFromFlags(bool daemon) {
  return Transport::FromFiles(absl::GetFlag(FLAGS_tls_cert), absl::GetFlag(FLAGS_tls_key),
                              absl::GetFlag(FLAGS_tls_ca), daemon);
}

absl::StatusOr<std::string> TokenFromFlags(const char* env) {
  const std::string file = absl::GetFlag(FLAGS_token_file);
  if (!file.empty()) return ReadToken(file, "--token-file");
  if (env != nullptr)
    if (const char* v = std::getenv(env); v != nullptr && *v != '\0') return std::string(v);
  return std::string();
}

}  // namespace treeray
